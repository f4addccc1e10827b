//! Replays the fuzzing corpus (`fuzz/corpus/load_scene/`) through the loader and the
//! settings of every stage: CI runs what the fuzzer has found, not the fuzzer. Every
//! input must load or give an error, never panic; the seeds made from `tests/data`
//! must load or fail as those do.

use std::path::Path;

use espelho_pipeline::settings::load_fuzz_input;

#[test]
fn every_corpus_input_loads_or_is_an_error_without_panicking() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/corpus/load_scene");
    let mut entries: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    entries.sort();
    assert!(entries.len() >= 30, "the corpus is missing: {} files in {}", entries.len(), dir.display());
    let (mut loaded, mut refused) = (0, 0);
    for path in &entries {
        let data = std::fs::read(path).unwrap();
        let result = std::panic::catch_unwind(|| load_fuzz_input(&data).map(|_| ()));
        match result {
            Err(_) => panic!("{} made the loader panic", path.display()),
            Ok(Ok(())) => loaded += 1,
            Ok(Err(message)) => {
                assert!(!message.is_empty());
                refused += 1;
            }
        }
        let name = path.file_name().unwrap().to_string_lossy();
        if name.starts_with("good") || name.starts_with("warn") {
            assert!(load_fuzz_input(&data).is_ok(), "{name} should load");
        }
        if name.starts_with("bad-") && name != "bad-huge_mesh" {
            assert!(load_fuzz_input(&data).is_err(), "{name} should be refused");
        }
    }
    assert!(loaded >= 2 && refused >= 20, "{loaded} loaded, {refused} refused");
}
