//! Property tests run twice per `cargo test`, for every crate of the workspace (their test
//! code expands these macros; nothing here is compiled into the library).
//!
//! A fixed seed alone draws the same cases every run, so a bug that one case in twenty runs
//! finds is never found; a random seed alone makes a failure hard to repeat. Each property
//! therefore runs once from a fixed seed (the same cases every run) and once from a random one,
//! printed with the test's output when it fails (`PROPTEST_RNG_SEED=N` repeats that run), half
//! of the cases each. A failing case's seed is kept by proptest's `FileFailurePersistence`
//! in the crate's `proptest-regressions/` file of the test's source, which is committed, and
//! replayed before any new case in both runs.

/// The property tests of the block, each as a module of two tests: `fixed_seed` and
/// `random_seed` (see the module docs). Takes what `proptest!` takes, with an optional
/// `#![proptest_config(..)]` whose case count the two runs share.
#[macro_export]
#[doc(hidden)]
macro_rules! seeded_proptest {
    (#![proptest_config($config:expr)]
     $($(#[$meta:meta])* fn $name:ident $args:tt $body:tt)*) => {
        $(
            mod $name {
                #[allow(unused_imports)]
                use super::*;
                ::proptest::proptest! {
                    #![proptest_config($crate::seeded_proptest_config!(fixed, $config))]
                    $(#[$meta])*
                    fn fixed_seed $args $body
                }
                ::proptest::proptest! {
                    #![proptest_config($crate::seeded_proptest_config!(random, $config))]
                    $(#[$meta])*
                    fn random_seed $args $body
                }
            }
        )*
    };
    ($($rest:tt)*) => {
        $crate::seeded_proptest! {
            #![proptest_config(::proptest::test_runner::Config::default())]
            $($rest)*
        }
    };
}

/// `config` for one of the two runs of [`seeded_proptest!`]: `fixed` (the first half of its
/// cases, from a fixed seed) or `random` (the other half, from a random seed or
/// `PROPTEST_RNG_SEED`, printed). Failures persist to the invoking source's regressions file,
/// for a hand-made `TestRunner` too.
#[macro_export]
#[doc(hidden)]
macro_rules! seeded_proptest_config {
    (fixed, $config:expr) => {{
        let mut c: ::proptest::test_runner::Config = $config;
        c.cases = c.cases.div_ceil(2);
        c.rng_seed = ::proptest::test_runner::RngSeed::Fixed(0x5eed_c0de);
        c.source_file = ::core::option::Option::Some(::core::file!());
        c
    }};
    (random, $config:expr) => {{
        let mut c: ::proptest::test_runner::Config = $config;
        let seed = ::std::env::var("PROPTEST_RNG_SEED")
            .ok()
            .and_then(|s| s.parse::<u64>().ok())
            .unwrap_or_else(|| {
                use ::std::hash::{BuildHasher, Hasher};
                ::std::collections::hash_map::RandomState::new()
                    .build_hasher()
                    .finish()
            });
        // Captured by the test harness: shown only when the test fails.
        ::std::eprintln!("proptest: random seed {seed} (PROPTEST_RNG_SEED={seed} repeats it)");
        c.cases = (c.cases / 2).max(1);
        c.rng_seed = ::proptest::test_runner::RngSeed::Fixed(seed);
        c.source_file = ::core::option::Option::Some(::core::file!());
        c
    }};
}
