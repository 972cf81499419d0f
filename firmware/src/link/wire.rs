//! The supervisor's values as the wire carries them, and the wire's refusals.

use super::*;

pub(super) fn area(r: Result<crate::supervisor::AreaReport, CommandError>) -> Reply {
    match r {
        Ok(a) => Reply::Area { changed: a.changed },
        Err(e) => Reply::Refused(refusal(e)),
    }
}

pub(super) fn wire_path(path: &[Seg]) -> Vec<Seg, MAX_PATH> {
    collect_at_most(path.iter().copied())
}

/// The first `N` items into a `Vec` (heapless's `collect` panics past its capacity).
pub(super) fn collect_at_most<T, const N: usize>(items: impl Iterator<Item = T>) -> Vec<T, N> {
    let mut v = Vec::new();
    for x in items.take(N) {
        // Cannot fail: at most `N` pushed.
        let _ = v.push(x);
    }
    v
}

/// The windows of `uas`'s flight as the wire carries them (the supervisor refuses a plan
/// whose gaps or lengths do not fit a `u16` of ticks).
pub(super) fn wire_windows<Sup: Station>(sup: &Sup, uas: u32) -> Vec<WireWindow, MAX_PATH> {
    let Some(f) = sup.flight(uas) else {
        return Vec::new();
    };
    if !matches!(sup.config().reservation, Reservation::TimeWindows { .. }) {
        return Vec::new();
    }
    let mut prev = sup.ticks(f.t_alloc);
    // A window that has left the pool (passed) is sent empty, at the previous start.
    collect_at_most(
        (0..usize::from(f.path_len())).map(|i| match sup.window_of(uas, i) {
            Some((_, start, end)) => {
                let w = WireWindow {
                    after: u16::try_from(start.since(prev)).unwrap_or(u16::MAX),
                    ticks: u16::try_from(end.since(start)).unwrap_or(u16::MAX),
                };
                prev = start;
                w
            }
            None => WireWindow { after: 0, ticks: 0 },
        }),
    )
}

pub(super) fn flight_info(f: &Flight, path: &[Seg], now: Step, slot: u16) -> FlightInfo {
    let state = if f.done() {
        FlightState::Done
    } else if f.overdue() || now >= f.t_check {
        FlightState::Overdue
    } else {
        FlightState::Flying
    };
    FlightInfo {
        uas: f.request.uas,
        state,
        start: f.request.start,
        goal: f.request.goal,
        submitted: f.request.submitted.get(),
        t_alloc: f.t_alloc.get(),
        t_max: f.t_max,
        t_check: f.t_check.get(),
        completed: f.completed,
        released: f.released,
        path: wire_path(path),
        speed_cm_s: f.speed_cm_s,
        reported_m: f.reported_m,
        conformance: match f.conformance() {
            Conformance::Conforming => WireConformance::Conforming,
            Conformance::Nonconforming => WireConformance::Nonconforming,
            Conformance::Contingent => WireConformance::Contingent,
        },
        slot,
        fixed_wing: !f.request.airframe.hovers(),
        overdue: f.overdue(),
        conflict: f.conflict(),
    }
}

/// The supervisor's request for the wire's (a submit's fields, once its endpoints are
/// segments, or a restored one).
pub(super) fn request_of(r: &RestoredRequest) -> Request {
    Request {
        uas: r.uas,
        start: r.start,
        goal: r.goal,
        submitted: Step(r.submitted),
        speed_cm_s: r.speed_cm_s,
        airframe: if r.fixed_wing {
            Airframe::FIXED_WING
        } else {
            Airframe::MULTIROTOR
        },
    }
}

pub(super) fn restore_error(e: crate::supervisor::RestoreError) -> RestoreError {
    use crate::supervisor::RestoreError as E;
    match e {
        E::NotFresh => RestoreError::NotFresh,
        E::SlotTaken(slot) => RestoreError::SlotTaken {
            slot: u16::try_from(slot).unwrap_or(u16::MAX),
        },
        E::Duplicate => RestoreError::Duplicate,
        E::BadPath => RestoreError::BadPath,
        E::BadField => RestoreError::BadField,
        E::Held { segment, by } => RestoreError::Held {
            segment: u32::from(segment),
            by,
        },
        E::QueueFull => RestoreError::QueueFull,
        E::PoolFull { needed, free } => RestoreError::PoolFull {
            needed: u16::try_from(needed).unwrap_or(u16::MAX),
            free: u16::try_from(free).unwrap_or(u16::MAX),
        },
        E::Incomplete => RestoreError::Incomplete,
        E::PathsFull => RestoreError::PathsFull,
    }
}

pub(super) fn time_info(c: &crate::supervisor::Config) -> TimeInfo {
    TimeInfo {
        motion: match c.motion {
            Motion::Paper => WireMotion::Paper,
            Motion::Physical => WireMotion::Physical,
        },
        dt_ms: c.dt_ms,
        max_speed_cm_s: c.max_speed_cm_s,
        nonconforming_after_s: c.nonconforming_after_s,
        contingent_after_s: c.contingent_after_s,
        reservation: match c.reservation {
            Reservation::WholePath => WireReservation::WholePath,
            Reservation::TimeWindows {
                tick_ms,
                headway_ticks,
            } => WireReservation::TimeWindows {
                tick_ms,
                headway_ticks,
            },
        },
    }
}

/// When the device expects flight `f` in each segment of its path.
pub(super) fn schedule<Sup: Station>(g: &GraphView<'_>, f: &Flight, sup: &Sup) -> ScheduleInfo {
    let c = sup.config();
    let path = sup.path(f);
    let path = path.get(..MAX_PATH.min(path.len())).unwrap_or(&[]);
    let entry = match (c.motion, c.reservation) {
        // Reserving in time: the step each window starts in (rounded down).
        (_, Reservation::TimeWindows { .. }) => {
            let (from, per_step) = (sup.ticks(f.t_alloc), sup.ticks(Step(1)).get().max(1));
            collect_at_most((0..path.len()).map(|i| {
                let start = sup.window_of(f.request.uas, i).map_or(Tick::ZERO, |w| w.1);
                u16::try_from(start.since(from) / per_step).unwrap_or(u16::MAX)
            }))
        }
        // One segment a step.
        (Motion::Paper, _) => collect_at_most((0..path.len()).map(|i| i as u16)),
        (Motion::Physical, _) => collect_at_most(
            motion::entry_steps(
                g,
                path,
                f.speed_cm_s as f32 / 100.0,
                c.dt_ms as f32 / 1000.0,
            )
            .map(|t| u16::try_from(t).unwrap_or(u16::MAX)),
        ),
    };
    ScheduleInfo {
        uas: f.request.uas,
        t_alloc: f.t_alloc.get(),
        entry,
        windows: wire_windows(sup, f.request.uas),
    }
}

pub(super) fn wire_event(e: Event) -> WireEvent {
    match e {
        Event::Allocated {
            uas,
            t_alloc,
            t_max,
            t_check,
        } => WireEvent::Allocated {
            uas,
            t_alloc: t_alloc.get(),
            t_max,
            t_check: t_check.get(),
        },
        Event::Rejected { uas, reason } => WireEvent::Rejected {
            uas,
            reason: reject_reason(reason),
        },
        Event::Released {
            uas,
            from,
            segments,
        } => WireEvent::Released {
            uas,
            from,
            count: segments,
        },
        Event::Overdue { uas, t_check } => WireEvent::Overdue {
            uas,
            t_check: t_check.get(),
        },
        Event::PathBlocked { uas, segment } => WireEvent::PathBlocked { uas, segment },
        Event::Nonconforming { uas, late_s } => WireEvent::Nonconforming { uas, late_s },
        Event::Contingent { uas, late_s } => WireEvent::Contingent { uas, late_s },
        Event::Conforming { uas } => WireEvent::Conforming { uas },
        Event::Retimed { uas, from, ticks } => WireEvent::Retimed { uas, from, ticks },
        Event::Conflict { uas, segment, with } => WireEvent::Conflict { uas, segment, with },
    }
}

pub(super) fn reject_reason(r: Rejected) -> RejectReason {
    match r {
        Rejected::FlightsFull => RejectReason::FlightsFull,
        Rejected::QueueFull => RejectReason::QueueFull,
        Rejected::DuplicateUas => RejectReason::DuplicateUas,
        Rejected::SubmittedInFuture => RejectReason::SubmittedInFuture,
        Rejected::NoPath => RejectReason::NoPath,
        Rejected::SpeedAboveMax => RejectReason::SpeedAboveMax,
        Rejected::Search(e) => match e {
            SearchError::NotASegment(_) => RejectReason::NoSuchSegment,
            SearchError::Inaccessible(_) => RejectReason::Closed,
            SearchError::DifferentComponents => RejectReason::Unreachable,
            SearchError::NoPath => RejectReason::NoPath,
            SearchError::PathTooLong { .. } => RejectReason::PathTooLong,
            SearchError::BudgetExhausted { .. } => RejectReason::BudgetExhausted,
            SearchError::GraphTooLarge { .. } => RejectReason::GraphTooLarge,
            // The search's memory, as the planner's states are reserving in time.
            SearchError::ScratchFull { .. } => RejectReason::PlannerFull,
        },
        Rejected::Plan(e) => match e {
            SippError::NotASegment => RejectReason::NoSuchSegment,
            SippError::NoPlan => RejectReason::NoPath,
            SippError::StatesFull => RejectReason::PlannerFull,
            SippError::BudgetExhausted => RejectReason::BudgetExhausted,
            SippError::PathTooLong => RejectReason::PathTooLong,
            // The speed is a request's cm/s or the configured maximum, which attach checked
            // to be above 0: a step's distance is positive.
            SippError::BadSpeed => RejectReason::SpeedAboveMax,
        },
        Rejected::WindowsFull => RejectReason::WindowsFull,
        Rejected::PathsFull => RejectReason::PathsFull,
    }
}

pub(super) fn refusal(e: CommandError) -> Refusal {
    match e {
        CommandError::UnknownFlight => Refusal::UnknownFlight,
        CommandError::NotFlying => Refusal::NotFlying,
        CommandError::Backwards { completed } => Refusal::Backwards { completed },
        CommandError::BeyondPath { len } => Refusal::BeyondPath { len },
        CommandError::NotASegment(s) => Refusal::NotASegment(s),
        CommandError::NotOnPath(s) => Refusal::NotOnPath(s),
        CommandError::TimeWentBackwards { now } => Refusal::TimeWentBackwards { now: now.get() },
        CommandError::BadBox => Refusal::BadBox,
        CommandError::ClosureLimit(s) => Refusal::ClosureLimit(s),
        CommandError::SkipsReleaseStep { next } => Refusal::SkipsReleaseStep { next: next.get() },
        CommandError::BadDistance => Refusal::BadDistance,
        // The link always passes the graph it attached: another one is a firmware bug.
        CommandError::WrongGraph => Refusal::Internal,
    }
}
