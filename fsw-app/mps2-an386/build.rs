//! Puts memory.x where the linker finds it, and the processor-in-the-loop recording
//! (`PIL_RECORDING`, a `pil-replay` file written by `pil-host record`) where the `pil`
//! binary includes it; without one it includes an empty file and says so at run time.
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    std::fs::copy("memory.x", out.join("memory.x")).expect("memory.x is readable");
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=PIL_RECORDING");
    let target = out.join("recording.bin");
    match std::env::var_os("PIL_RECORDING") {
        Some(path) => {
            let path = PathBuf::from(path);
            println!("cargo:rerun-if-changed={}", path.display());
            if let Err(e) = std::fs::copy(&path, &target) {
                panic!("PIL_RECORDING={}: {e}", path.display());
            }
        }
        None => std::fs::write(&target, []).expect("OUT_DIR is writable"),
    }
}
