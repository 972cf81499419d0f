//! Time, a leaf module that every other one may use: the supervisor's steps and the ticks
//! that reserving in time counts in. Both are `u32`s; the names say which a value is.

/// A step of Algorithm 1, the paper's `k`: what `Tick` commands advance, what `T_max`,
/// `T_check`, `N_T` and waits are counted in (`Config::dt_ms` long under physical motion).
pub type Step = u32;

/// A tick of reserving in time (`Reservation::TimeWindows { tick_ms }`): what SIPP's plans
/// and the windows of the reservation table are counted in, several to a step.
pub type Tick = u32;
