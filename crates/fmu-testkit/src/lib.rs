//! Test subjects for the FMI importer, built with the machine's C compiler (`cc`).
//!
//! - [`reference_fmu`]: one of the Modelica Association's Reference FMUs, built from the
//!   sources in `../shared/reference-fmus` (or `$SEI_REFERENCE_FMUS`), FMI 2.0 or 3.0.
//! - [`faulty_fmu`]: the toolkit's own misbehaving FMU (`c/faulty.c`).
//!
//! Test code: failures panic with the reason.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The Reference FMUs' source tree, if present. `$SEI_REFERENCE_FMUS` overrides the default
/// `<workspace>/../shared/reference-fmus`; `.ci/run` sets it to `absent` when the tree is
/// not on the machine, and the tests that need it then say so and skip.
pub fn reference_sources() -> Option<PathBuf> {
    let dir = match std::env::var_os("SEI_REFERENCE_FMUS") {
        Some(v) if v == "absent" => return None,
        Some(v) => PathBuf::from(v),
        None => Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference-fmus"),
    };
    if dir.join("include/fmi3Functions.h").is_file() {
        Some(dir)
    } else {
        panic!(
            "the Reference FMUs' sources are not at {} (set SEI_REFERENCE_FMUS to their directory, or to `absent` to skip the tests that need them)",
            dir.display()
        );
    }
}

fn platform(version: u8) -> &'static str {
    if version == 2 {
        "linux64"
    } else {
        "x86_64-linux"
    }
}

fn compile<S: AsRef<std::ffi::OsStr>>(out: &Path, args: &[S]) {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let st = Command::new(&cc)
        .args(["-shared", "-fPIC", "-O1", "-o"])
        .arg(out)
        .args(args)
        .status()
        .unwrap_or_else(|e| panic!("cannot run the C compiler {cc}: {e}"));
    assert!(
        st.success(),
        "the C compiler failed building {}",
        out.display()
    );
}

/// Zip `files` (archive name, file on disk) into `fmu`.
pub fn pack(fmu: &Path, files: &[(String, PathBuf)]) {
    let f = std::fs::File::create(fmu).unwrap_or_else(|e| panic!("{}: {e}", fmu.display()));
    let mut z = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    for (name, path) in files {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        z.start_file(name.as_str(), opts)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        z.write_all(&bytes)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
    }
    z.finish()
        .unwrap_or_else(|e| panic!("{}: {e}", fmu.display()));
}

/// Build the Reference FMU `model` (e.g. `"Dahlquist"`) for FMI `version` (2 or 3) in `dir`;
/// returns the `.fmu` path, or `None` if the sources are absent.
pub fn reference_fmu(model: &str, version: u8, dir: &Path) -> Option<PathBuf> {
    let src = reference_sources()?;
    let lib = dir.join(format!("{model}{version}.so"));
    let mdir = src.join(model);
    let args: Vec<std::ffi::OsString> = vec![
        format!("-DFMI_VERSION={version}").into(),
        "-DDISABLE_PREFIX".into(),
        "-I".into(),
        src.join("include").into(),
        "-I".into(),
        mdir.clone().into(),
        mdir.join("model.c").into(),
        src.join(format!("src/fmi{version}Functions.c")).into(),
        src.join("src/cosimulation.c").into(),
    ];
    compile(&lib, &args);
    let fmu = dir.join(format!("{model}-fmi{version}.fmu"));
    pack(
        &fmu,
        &[
            (
                "modelDescription.xml".into(),
                mdir.join(format!("FMI{version}.xml")),
            ),
            (format!("binaries/{}/{model}.so", platform(version)), lib),
        ],
    );
    Some(fmu)
}

/// The reference output CSV shipped beside a Reference FMU.
pub fn reference_output(model: &str) -> Option<PathBuf> {
    Some(
        reference_sources()?
            .join(model)
            .join(format!("{model}_out.csv")),
    )
}

/// Build the toolkit's faulty FMU (`c/faulty.c`, FMI 2.0 co-simulation) in `dir`.
pub fn faulty_fmu(dir: &Path) -> PathBuf {
    faulty_with("faulty.xml", "faulty.fmu", dir)
}

/// The faulty FMU with a d-q port (`c/faulty-dq.xml`), for the tools' probe.
pub fn faulty_dq_fmu(dir: &Path) -> PathBuf {
    faulty_with("faulty-dq.xml", "faulty-dq.fmu", dir)
}

/// The toolkit's minimal inverter FMU on the d-q block port (`c/block.c`, FMI 2.0 model
/// exchange and co-simulation, a fault after `fault_after` evaluations), for scenarios.
pub fn block_fmu(dir: &Path) -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("c");
    let lib = dir.join("block.so");
    compile(&lib, &[here.join("block.c").as_os_str(), "-lm".as_ref()]);
    let fmu = dir.join("block.fmu");
    pack(
        &fmu,
        &[
            ("modelDescription.xml".into(), here.join("block.xml")),
            ("binaries/linux64/block.so".into(), lib),
        ],
    );
    fmu
}

/// Whether this host confines FMUs: `false` where `.ci/run` found no user namespaces and
/// set `SEI_ALLOW_UNCONFINED_FMU=1` (the tests of the confinement then say SKIP).
pub fn host_confines() -> bool {
    let off = std::env::var_os("SEI_ALLOW_UNCONFINED_FMU").is_some_and(|v| v == "1");
    if off {
        eprintln!("SKIP: SEI_ALLOW_UNCONFINED_FMU=1: this host runs FMUs unconfined");
    }
    !off
}

/// The block FMU with a free integrator: a frame angle `delta` nothing reads
/// (`c/block.c` built with `-DFREE_ANGLE`, `c/block-angle.xml`).
pub fn block_angle_fmu(dir: &Path) -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("c");
    let lib = dir.join("block-angle.so");
    compile(
        &lib,
        &[
            here.join("block.c").as_os_str(),
            "-DFREE_ANGLE".as_ref(),
            "-lm".as_ref(),
        ],
    );
    let fmu = dir.join("block-angle.fmu");
    pack(
        &fmu,
        &[
            ("modelDescription.xml".into(), here.join("block-angle.xml")),
            ("binaries/linux64/block.so".into(), lib),
        ],
    );
    fmu
}

/// What the hostile FMU (`c/hostile.c`) is told at build time: a secret file to read, a
/// file to create, a process (the tool) to signal and trace.
#[derive(Clone, Debug, Default)]
pub struct Targets {
    /// A file it tries to read (`SECRET`).
    pub secret: Option<PathBuf>,
    /// A file it tries to create (`PLANT`), writing into it what it read of `secret`.
    pub plant: Option<PathBuf>,
    /// A file it tries to empty and rewrite (`REWRITE`), with the bytes of a second file
    /// (`REWRITE_FROM`) if given.
    pub rewrite: Option<(PathBuf, Option<PathBuf>)>,
    /// A process it tries to signal and trace (`TOOL_PID`).
    pub tool_pid: Option<u32>,
}

/// Build the toolkit's hostile FMU (`c/hostile.c`, FMI 2.0 co-simulation with the d-q
/// port) in `dir`, aimed at `targets`.
pub fn hostile_fmu(dir: &Path, targets: &Targets) -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("c");
    let lib = dir.join("hostile.so");
    let mut args: Vec<std::ffi::OsString> = vec![here.join("hostile.c").into()];
    let quoted = |p: &Path| format!("\"{}\"", p.display());
    if let Some(p) = &targets.secret {
        args.push(format!("-DSECRET={}", quoted(p)).into());
    }
    if let Some(p) = &targets.plant {
        args.push(format!("-DPLANT={}", quoted(p)).into());
    }
    if let Some((p, from)) = &targets.rewrite {
        args.push(format!("-DREWRITE={}", quoted(p)).into());
        if let Some(f) = from {
            args.push(format!("-DREWRITE_FROM={}", quoted(f)).into());
        }
    }
    if let Some(pid) = targets.tool_pid {
        args.push(format!("-DTOOL_PID={pid}").into());
    }
    compile(&lib, &args);
    let fmu = dir.join("hostile.fmu");
    pack(
        &fmu,
        &[
            ("modelDescription.xml".into(), here.join("hostile.xml")),
            ("binaries/linux64/hostile.so".into(), lib),
        ],
    );
    fmu
}

fn faulty_with(description: &str, name: &str, dir: &Path) -> PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR")).join("c");
    let lib = dir.join(format!("{name}.so"));
    compile(&lib, &[here.join("faulty.c")]);
    let fmu = dir.join(name);
    pack(
        &fmu,
        &[
            ("modelDescription.xml".into(), here.join(description)),
            ("binaries/linux64/faulty.so".into(), lib),
        ],
    );
    fmu
}

/// Write a zip of `files` (archive name, bytes), stored without compression, exactly as
/// given: unlike [`pack`], two entries may share a name (an archive the zip crate's writer
/// refuses to make, which a hostile vendor makes by hand).
pub fn pack_raw(fmu: &Path, files: &[(&str, &[u8])]) {
    let mut out: Vec<u8> = Vec::new();
    let mut central: Vec<u8> = Vec::new();
    let le16 = |v: &mut Vec<u8>, x: u16| v.extend_from_slice(&x.to_le_bytes());
    let le32 = |v: &mut Vec<u8>, x: u32| v.extend_from_slice(&x.to_le_bytes());
    for (name, bytes) in files {
        let mut crc = flate2::Crc::new();
        crc.update(bytes);
        let (crc, size, offset) = (crc.sum(), bytes.len() as u32, out.len() as u32);
        // Local file header.
        le32(&mut out, 0x0403_4b50);
        for x in [20u16, 0, 0, 0, 0] {
            le16(&mut out, x); // version, flags, method (stored), time, date
        }
        for x in [crc, size, size] {
            le32(&mut out, x);
        }
        le16(&mut out, name.len() as u16);
        le16(&mut out, 0);
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(bytes);
        // Central directory entry.
        le32(&mut central, 0x0201_4b50);
        for x in [20u16, 20, 0, 0, 0, 0] {
            le16(&mut central, x); // made by, needed, flags, method, time, date
        }
        for x in [crc, size, size] {
            le32(&mut central, x);
        }
        for x in [name.len() as u16, 0, 0, 0, 0] {
            le16(&mut central, x); // name, extra, comment lengths, disk, internal attrs
        }
        le32(&mut central, 0); // external attributes
        le32(&mut central, offset);
        central.extend_from_slice(name.as_bytes());
    }
    let (cd_offset, cd_size) = (out.len() as u32, central.len() as u32);
    out.extend_from_slice(&central);
    le32(&mut out, 0x0605_4b50);
    for x in [0u16, 0, files.len() as u16, files.len() as u16] {
        le16(&mut out, x);
    }
    le32(&mut out, cd_size);
    le32(&mut out, cd_offset);
    le16(&mut out, 0);
    std::fs::write(fmu, out).unwrap_or_else(|e| panic!("{}: {e}", fmu.display()));
}
