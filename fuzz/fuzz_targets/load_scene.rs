//! Scene loading and settings under the fuzzer: any bytes, split into TOML, OBJ and
//! MTL at NUL bytes, must load or give an error, never panic. See
//! docs/numerical-stability.md ("Bad input, faults and fuzzing").
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = espelho_pipeline::settings::load_fuzz_input(data);
});
