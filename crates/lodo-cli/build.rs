//! Embed libtorch's library folder as an rpath, so `target/release/lodo` runs without `LD_LIBRARY_PATH`.
//! (libtorch_cpu.so finds its CUDA runtime stubs through its own `$ORIGIN` rpath.)

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    if let Some(dir) = std::env::var_os("LIBTORCH") {
        let lib = std::path::Path::new(&dir).join("lib");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
