use crate::BenchArgs;
pub fn run(_args: &BenchArgs) -> Result<(), String> {
    Err("not yet".into())
}
