#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fluidswarm_fuzz::ros2_cdr(data));
