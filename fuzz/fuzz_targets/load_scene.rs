//! Scene loading under the fuzzer: any bytes, split into TOML, OBJ and MTL at NUL
//! bytes, must load or give an error, never panic. See the README's "Fuzzing".
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let _ = espelho_scene::builder::load_fuzz_input(data);
});
