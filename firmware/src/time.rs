//! Time, a leaf module that every other one may use: the supervisor's steps and the ticks
//! that reserving in time counts in.
//!
//! [`Step`] and [`Tick`] are types of their own, so that one cannot be passed where the other
//! is meant (a step is several ticks: `Config::dt_ms / tick_ms`): [`Tick::of_step`] is the
//! one way from one to the other. Both are instants; a length of time (`N_T`, a wait,
//! `T_max`, a crossing, a headway, SIPP's bound on the time left) is a plain `u32` of the
//! unit, added with `saturating_add` and measured with `since`. `#[repr(transparent)]` gives
//! them the `u32`'s layout and ABI; the code built is the `u32`'s but where the optimiser
//! inlines differently (measured with `bench firmware`: the time-windows search +0.6%
//! instructions, the whole-path search byte for byte the same).

/// An instant of Algorithm 1, the paper's `k`, in steps from the start: what `Tick`
/// commands advance to, what allocation, `T_check` and submission happen at
/// (`Config::dt_ms` long under physical motion).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(transparent)]
pub struct Step(pub u32);

/// An instant of reserving in time (`Reservation::TimeWindows { tick_ms }`), in ticks from
/// step 0: what SIPP's plans and the windows of the reservation table are counted in,
/// several to a step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[repr(transparent)]
pub struct Tick(pub u32);

impl Tick {
    /// The first tick of step `k`, `ticks_per_step` ticks a step (saturating at
    /// [`Tick::MAX`]).
    #[inline(always)]
    pub const fn of_step(k: Step, ticks_per_step: u32) -> Self {
        Self(k.0.saturating_mul(ticks_per_step))
    }
}

/// What both instants have: their arithmetic with lengths (`u32`), their order (the
/// `u32`'s, each comparison written out: the derived one goes through `partial_cmp`, which
/// the search's loops inline less readily, measured as a larger `.text`), and conversions.
macro_rules! instant {
    ($t:ident, $unit:literal, $zero:literal) => {
        impl $t {
            #[doc = $zero]
            pub const ZERO: Self = Self(0);
            /// The end of time (an open-ended gap ends here, a saturated sum too).
            pub const MAX: Self = Self(u32::MAX);

            #[doc = concat!("The ", $unit, " from the start.")]
            #[inline(always)]
            pub const fn get(self) -> u32 {
                self.0
            }

            #[doc = concat!("`n` ", $unit, " later, saturating at `MAX`.")]
            #[inline(always)]
            pub const fn saturating_add(self, n: u32) -> Self {
                Self(self.0.saturating_add(n))
            }

            #[doc = concat!("`n` ", $unit, " earlier, saturating at `ZERO`.")]
            #[inline(always)]
            pub const fn saturating_sub(self, n: u32) -> Self {
                Self(self.0.saturating_sub(n))
            }

            #[doc = concat!("`n` ", $unit, " later, `None` past `MAX`.")]
            #[inline(always)]
            pub const fn checked_add(self, n: u32) -> Option<Self> {
                match self.0.checked_add(n) {
                    Some(t) => Some(Self(t)),
                    None => None,
                }
            }

            #[doc = concat!("The ", $unit, " from `earlier` to `self` (0 when `earlier` is later).")]
            #[inline(always)]
            pub const fn since(self, earlier: Self) -> u32 {
                self.0.saturating_sub(earlier.0)
            }
        }

        impl PartialOrd for $t {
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

        impl Ord for $t {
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

        impl From<u32> for $t {
            #[inline(always)]
            fn from(t: u32) -> Self {
                Self(t)
            }
        }

        impl From<$t> for u32 {
            #[inline(always)]
            fn from(t: $t) -> Self {
                t.0
            }
        }

        impl core::fmt::Display for $t {
            fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
                self.0.fmt(f)
            }
        }
    };
}

instant!(Step, "steps", "Step 0, when the supervisor starts.");
instant!(Tick, "ticks", "Step 0's first tick.");
