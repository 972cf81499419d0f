//! Time, a leaf module that every other one may use: the supervisor's steps and the ticks
//! that reserving in time counts in.
//!
//! [`Tick`] is a type of its own, so that a step can no longer be passed where a tick is
//! meant (a step is several ticks: `Config::dt_ms / tick_ms`): [`Tick::of_step`] is the one
//! way from one to the other. A tick is an instant; a length of time in ticks (a crossing, a
//! headway, a bound on the time left) is a plain `u32`, added with [`Tick::saturating_add`]
//! and measured with [`Tick::since`]. `#[repr(transparent)]`: the code built is the `u32`'s.

/// A step of Algorithm 1, the paper's `k`: what `Tick` commands advance, what `T_max`,
/// `T_check`, `N_T` and waits are counted in (`Config::dt_ms` long under physical motion).
pub type Step = u32;

/// An instant of reserving in time (`Reservation::TimeWindows { tick_ms }`), in ticks from
/// step 0: what SIPP's plans and the windows of the reservation table are counted in,
/// several to a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(transparent)]
pub struct Tick(pub u32);

impl Tick {
    /// Step 0's first tick.
    pub const ZERO: Self = Self(0);
    /// The end of time: an open-ended gap ends here, and a crossing that never ends too.
    pub const MAX: Self = Self(u32::MAX);

    /// The ticks from step 0.
    #[inline(always)]
    pub const fn get(self) -> u32 {
        self.0
    }

    /// The first tick of step `k`, `ticks_per_step` ticks a step (saturating at
    /// [`Tick::MAX`]).
    #[inline(always)]
    pub const fn of_step(k: Step, ticks_per_step: u32) -> Self {
        Self(k.saturating_mul(ticks_per_step))
    }

    /// `n` ticks later, saturating at [`Tick::MAX`].
    #[inline(always)]
    pub const fn saturating_add(self, n: u32) -> Self {
        Self(self.0.saturating_add(n))
    }

    /// `n` ticks earlier, saturating at [`Tick::ZERO`].
    #[inline(always)]
    pub const fn saturating_sub(self, n: u32) -> Self {
        Self(self.0.saturating_sub(n))
    }

    /// `n` ticks later, `None` past [`Tick::MAX`].
    #[inline(always)]
    pub const fn checked_add(self, n: u32) -> Option<Self> {
        match self.0.checked_add(n) {
            Some(t) => Some(Self(t)),
            None => None,
        }
    }

    /// The ticks from `earlier` to `self` (0 when `earlier` is later).
    #[inline(always)]
    pub const fn since(self, earlier: Self) -> u32 {
        self.0.saturating_sub(earlier.0)
    }
}

// The order is the `u32`'s, each comparison written out: the derived one goes through
// `partial_cmp`, which the search's loops inline less readily (measured: a larger `.text`).
impl PartialOrd for Tick {
    #[inline(always)]
    fn partial_cmp(&self, other: &Self) -> Option<core::cmp::Ordering> {
        Some(self.cmp(other))
    }
    #[inline(always)]
    fn lt(&self, other: &Self) -> bool {
        self.0 < other.0
    }
    #[inline(always)]
    fn le(&self, other: &Self) -> bool {
        self.0 <= other.0
    }
    #[inline(always)]
    fn gt(&self, other: &Self) -> bool {
        self.0 > other.0
    }
    #[inline(always)]
    fn ge(&self, other: &Self) -> bool {
        self.0 >= other.0
    }
}

impl Ord for Tick {
    #[inline(always)]
    fn cmp(&self, other: &Self) -> core::cmp::Ordering {
        self.0.cmp(&other.0)
    }
    #[inline(always)]
    fn max(self, other: Self) -> Self {
        Self(self.0.max(other.0))
    }
    #[inline(always)]
    fn min(self, other: Self) -> Self {
        Self(self.0.min(other.0))
    }
    #[inline(always)]
    fn clamp(self, min: Self, max: Self) -> Self {
        Self(self.0.clamp(min.0, max.0))
    }
}

impl From<u32> for Tick {
    #[inline(always)]
    fn from(t: u32) -> Self {
        Self(t)
    }
}

impl From<Tick> for u32 {
    #[inline(always)]
    fn from(t: Tick) -> Self {
        t.0
    }
}

impl core::fmt::Display for Tick {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        self.0.fmt(f)
    }
}
