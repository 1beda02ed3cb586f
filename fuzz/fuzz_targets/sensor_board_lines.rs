#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| coincide_fuzz::sensor_board_lines(data));
