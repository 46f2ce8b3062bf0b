#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fluidswarm_fuzz::world_state(data));
