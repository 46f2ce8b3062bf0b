#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fluidswarm_fuzz::ccl_command(data));
