//! The city parser on arbitrary bytes: an error or a valid city, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(city) = host_tools::city::City::parse(data, "fuzz.json") {
        assert!(city.validate().is_ok());
    }
});
