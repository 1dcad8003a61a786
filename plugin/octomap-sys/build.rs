//! Compiles the C shim over OctoMap as C++ and generates its Rust side
//! with bindgen from the shim's C header alone.

use std::path::PathBuf;

fn main() {
    println!("cargo:rerun-if-changed=shim/shim.h");
    println!("cargo:rerun-if-changed=shim/shim.cpp");
    let octomap = match pkg_config::Config::new().atleast_version("1.9").cargo_metadata(false).probe("octomap") {
        Ok(lib) => lib,
        Err(e) => {
            eprintln!(
                "octomap-sys: OctoMap not found through pkg-config ({e}).\n\
                 Install Debian's liboctomap-dev (and libclang-dev for bindgen): `.ci/deps` does."
            );
            std::process::exit(1);
        }
    };
    let mut build = cc::Build::new();
    // NDEBUG: OctoMap's header templates, instantiated in the shim, print
    // "Writing N nodes to output stream..." to stderr on every write without it.
    build.cpp(true).file("shim/shim.cpp").flag_if_supported("-std=c++17").warnings(false).define("NDEBUG", None);
    for dir in &octomap.include_paths {
        build.include(dir);
    }
    build.compile("stairway_octomap_shim");
    // After the shim, so that the linker resolves the shim's references.
    for dir in &octomap.link_paths {
        println!("cargo:rustc-link-search=native={}", dir.display());
    }
    for lib in &octomap.libs {
        println!("cargo:rustc-link-lib={lib}");
    }
    println!("cargo:rustc-link-lib=stdc++");
    let bindings = bindgen::Builder::default()
        .header("shim/shim.h")
        .allowlist_function("stw_.*")
        .allowlist_type("stw_.*")
        .opaque_type("stw_octree")
        .generate()
        .unwrap_or_else(|e| {
            eprintln!("octomap-sys: bindgen failed on shim/shim.h ({e}); is libclang-dev installed?");
            std::process::exit(1);
        });
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap_or_else(|_| ".".into())).join("bindings.rs");
    if let Err(e) = bindings.write_to_file(&out) {
        eprintln!("octomap-sys: cannot write {}: {e}", out.display());
        std::process::exit(1);
    }
}
