//! What the link handler asks of the supervisor: [`Station`], the calls it makes, so that the
//! handler (and a board's main loop) are generic over one type instead of repeating the
//! supervisor's capacities and policy, as heapless's `VecView` spares its users the const
//! generic. [`Supervisor`] implements it for every capacity and policy.

use skyroad_shared::GraphView;

use crate::astar::Seg;
use crate::supervisor::{
    AreaReport, CapacityError, CommandError, Config, Flight, Outbox, Policy, Request, RequestReply,
    RestoreError, Standing, StepReport, Supervisor, UasId,
};
use crate::time::{Step, Tick};

/// A ground station's supervisor as the link handler drives it: each call is the
/// [`Supervisor`] method of the same name.
pub trait Station {
    /// Segments the supervisor holds (its `SEGS`).
    const SEGMENTS: usize;
    /// Flight slots (its `FLIGHTS`).
    const FLIGHTS: usize;
    /// Segments a path may have (its `PATH`).
    const PATH: usize;
    /// Waiting requests (its `QUEUE`).
    const QUEUE: usize;
    /// [`Supervisor::attach_with`].
    fn attach_with(&mut self, g: &GraphView<'_>, cfg: Config) -> Result<(), CapacityError>;
    /// [`Supervisor::attach`].
    fn attach(&mut self, g: &GraphView<'_>) -> Result<(), CapacityError>;
    /// [`Supervisor::config`].
    fn config(&self) -> &Config;
    /// [`Supervisor::now`].
    fn now(&self) -> Step;
    /// [`Supervisor::ticks`].
    fn ticks(&self, k: Step) -> Tick;
    /// [`Supervisor::flights`].
    fn flights(&self) -> impl Iterator<Item = &Flight>;
    /// [`Supervisor::flight`].
    fn flight(&self, uas: UasId) -> Option<&Flight>;
    /// [`Supervisor::path`].
    fn path(&self, f: &Flight) -> &[Seg];
    /// [`Supervisor::window_of`].
    fn window_of(&self, uas: UasId, i: usize) -> Option<(Seg, Tick, Tick)>;
    /// [`Supervisor::waiting`].
    fn waiting(&self) -> impl Iterator<Item = &Request>;
    /// [`Supervisor::slot_of_uas`].
    fn slot_of_uas(&self, uas: UasId) -> Option<usize>;
    /// [`Supervisor::occupancy`].
    fn occupancy(&self) -> (u32, u32);
    /// [`Supervisor::step`].
    fn step(
        &mut self,
        g: &GraphView<'_>,
        k: Step,
        out: &mut impl Outbox,
    ) -> Result<StepReport, CommandError>;
    /// [`Supervisor::submit`].
    fn submit(&mut self, g: &GraphView<'_>, req: Request) -> Result<RequestReply, CommandError>;
    /// [`Supervisor::progress`].
    fn progress(&mut self, uas: UasId, completed: u16) -> Result<(), CommandError>;
    /// [`Supervisor::progress_m`].
    fn progress_m(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        metres: f32,
    ) -> Result<(), CommandError>;
    /// [`Supervisor::progress_at`].
    fn progress_at(&mut self, uas: UasId, segment: u32) -> Result<(), CommandError>;
    /// [`Supervisor::arrived`].
    fn arrived(&mut self, uas: UasId) -> Result<(), CommandError>;
    /// [`Supervisor::cancel`].
    fn cancel(&mut self, uas: UasId) -> Result<(), CommandError>;
    /// [`Supervisor::close`].
    fn close(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError>;
    /// [`Supervisor::reopen`].
    fn reopen(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError>;
    /// [`Supervisor::close_box`].
    fn close_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError>;
    /// [`Supervisor::reopen_box`].
    fn reopen_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError>;
    /// [`Supervisor::is_fresh`].
    fn is_fresh(&self) -> bool;
    /// [`Supervisor::restore_clock`].
    fn restore_clock(&mut self, k: Step) -> Result<(), RestoreError>;
    /// [`Supervisor::restore_flight`].
    fn restore_flight(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        req: Request,
        path: (&[Seg], u16),
        st: Standing,
    ) -> Result<(), RestoreError>;
    /// [`Supervisor::restore_path`].
    fn restore_path(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        more: &[Seg],
    ) -> Result<(), RestoreError>;
    /// [`Supervisor::restore_windows`].
    fn restore_windows(
        &mut self,
        uas: UasId,
        windows: impl Iterator<Item = (u32, u32)> + Clone,
    ) -> Result<(), RestoreError>;
    /// [`Supervisor::restore_waiting`].
    fn restore_waiting(&mut self, req: Request) -> Result<(), RestoreError>;
    /// [`Supervisor::restore_complete`].
    fn restore_complete(&self) -> bool;
}

impl<
        const SEGS: usize,
        const FLIGHTS: usize,
        const PATH: usize,
        const QUEUE: usize,
        P: Policy,
        const POOL: usize,
    > Station for Supervisor<SEGS, FLIGHTS, PATH, QUEUE, P, POOL>
{
    const SEGMENTS: usize = SEGS;
    const FLIGHTS: usize = FLIGHTS;
    const PATH: usize = PATH;
    const QUEUE: usize = QUEUE;
    fn attach_with(&mut self, g: &GraphView<'_>, cfg: Config) -> Result<(), CapacityError> {
        Supervisor::attach_with(self, g, cfg)
    }
    fn attach(&mut self, g: &GraphView<'_>) -> Result<(), CapacityError> {
        Supervisor::attach(self, g)
    }
    fn config(&self) -> &Config {
        Supervisor::config(self)
    }
    fn now(&self) -> Step {
        Supervisor::now(self)
    }
    fn ticks(&self, k: Step) -> Tick {
        Supervisor::ticks(self, k)
    }
    fn flights(&self) -> impl Iterator<Item = &Flight> {
        Supervisor::flights(self)
    }
    fn flight(&self, uas: UasId) -> Option<&Flight> {
        Supervisor::flight(self, uas)
    }
    fn path(&self, f: &Flight) -> &[Seg] {
        Supervisor::path(self, f)
    }
    fn window_of(&self, uas: UasId, i: usize) -> Option<(Seg, Tick, Tick)> {
        Supervisor::window_of(self, uas, i)
    }
    fn waiting(&self) -> impl Iterator<Item = &Request> {
        Supervisor::waiting(self)
    }
    fn slot_of_uas(&self, uas: UasId) -> Option<usize> {
        Supervisor::slot_of_uas(self, uas)
    }
    fn occupancy(&self) -> (u32, u32) {
        Supervisor::occupancy(self)
    }
    fn step(
        &mut self,
        g: &GraphView<'_>,
        k: Step,
        out: &mut impl Outbox,
    ) -> Result<StepReport, CommandError> {
        Supervisor::step(self, g, k, out)
    }
    fn submit(&mut self, g: &GraphView<'_>, req: Request) -> Result<RequestReply, CommandError> {
        Supervisor::submit(self, g, req)
    }
    fn progress(&mut self, uas: UasId, completed: u16) -> Result<(), CommandError> {
        Supervisor::progress(self, uas, completed)
    }
    fn progress_m(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        metres: f32,
    ) -> Result<(), CommandError> {
        Supervisor::progress_m(self, g, uas, metres)
    }
    fn progress_at(&mut self, uas: UasId, segment: u32) -> Result<(), CommandError> {
        Supervisor::progress_at(self, uas, segment)
    }
    fn arrived(&mut self, uas: UasId) -> Result<(), CommandError> {
        Supervisor::arrived(self, uas)
    }
    fn cancel(&mut self, uas: UasId) -> Result<(), CommandError> {
        Supervisor::cancel(self, uas)
    }
    fn close(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        Supervisor::close(self, segments, out)
    }
    fn reopen(
        &mut self,
        segments: &[u32],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        Supervisor::reopen(self, segments, out)
    }
    fn close_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        Supervisor::close_box(self, g, min, max, out)
    }
    fn reopen_box(
        &mut self,
        g: &GraphView<'_>,
        min: [f32; 3],
        max: [f32; 3],
        out: &mut impl Outbox,
    ) -> Result<AreaReport, CommandError> {
        Supervisor::reopen_box(self, g, min, max, out)
    }
    fn is_fresh(&self) -> bool {
        Supervisor::is_fresh(self)
    }
    fn restore_clock(&mut self, k: Step) -> Result<(), RestoreError> {
        Supervisor::restore_clock(self, k)
    }
    fn restore_flight(
        &mut self,
        g: &GraphView<'_>,
        slot: usize,
        req: Request,
        path: (&[Seg], u16),
        st: Standing,
    ) -> Result<(), RestoreError> {
        Supervisor::restore_flight(self, g, slot, req, path, st)
    }
    fn restore_path(
        &mut self,
        g: &GraphView<'_>,
        uas: UasId,
        more: &[Seg],
    ) -> Result<(), RestoreError> {
        Supervisor::restore_path(self, g, uas, more)
    }
    fn restore_windows(
        &mut self,
        uas: UasId,
        windows: impl Iterator<Item = (u32, u32)> + Clone,
    ) -> Result<(), RestoreError> {
        Supervisor::restore_windows(self, uas, windows)
    }
    fn restore_waiting(&mut self, req: Request) -> Result<(), RestoreError> {
        Supervisor::restore_waiting(self, req)
    }
    fn restore_complete(&self) -> bool {
        Supervisor::restore_complete(self)
    }
}
