#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| fluidswarm_fuzz::decode_deploy_reply(data));
