//! `gain-cert export-fmu`: the inverter of a parameter file as an FMI 2.0 FMU whose
//! parameters are inside its shared library, not in its model description: on the d-q port
//! or the three-phase port (`--port abc`), for an operator (co-simulation only, nothing but
//! the port exposed: the default) or for certification (`--for certification`: model
//! exchange with named states and directional derivatives, d-q port only;
//! `sei_ibr::fmu::Audience`).
//!
//! The library is the template `libsei_ibr_fmu.so` (crate `sei-ibr-fmu`, built with the
//! workspace); the export writes the parameter file into the template's parameter slot
//! (`sei_ibr::embed`), writes `modelDescription.xml` (`sei_ibr::fmu`) with the instantiation
//! token derived from the parameters, and zips both.

use crate::error::{Error, Result};
use sei_ibr::embed;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The template library's file name.
pub const LIBRARY_FILE: &str = "libsei_ibr_fmu.so";

/// The template library: `explicit`, else `$SEI_IBR_FMU_LIBRARY`, else beside this program
/// (or in its `deps/`, where Cargo puts it when building tests).
pub fn locate_library(explicit: Option<&Path>) -> Result<PathBuf> {
    if let Some(p) = explicit {
        return Ok(p.to_path_buf());
    }
    if let Some(p) = std::env::var_os("SEI_IBR_FMU_LIBRARY") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().map_err(|e| Error::Usage {
        flag: "--library".into(),
        detail: format!("cannot locate this program: {e}"),
    })?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    let candidates = [
        dir.join(LIBRARY_FILE),
        dir.join("deps").join(LIBRARY_FILE),
        dir.parent()
            .map(|d| d.join(LIBRARY_FILE))
            .unwrap_or_default(),
    ];
    candidates.iter().find(|p| p.is_file()).cloned().ok_or_else(|| Error::Usage {
        flag: "--library".into(),
        detail: format!(
            "the FMU template {LIBRARY_FILE} is not beside {} (build the workspace with `cargo build --release`, or give --library)",
            sei_io::text::path(&exe)
        ),
    })
}

/// The bytes of the `.fmu` for the parameter file `ibr` (its text `text`) on `port`, named
/// `model_name` (default: the file's `name`).
pub fn export(
    ibr: &Path,
    text: &str,
    library: &Path,
    model_name: Option<&str>,
    port: sei_ibr::fmu::Port,
    audience: sei_ibr::fmu::Audience,
) -> Result<Vec<u8>> {
    let input = |detail: String| Error::Input {
        path: ibr.to_path_buf(),
        detail,
    };
    // The FMU carries one binary, stored as FMI 2.0's linux64 one: the template must be it.
    if !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
        return Err(Error::Usage {
            flag: "export-fmu".into(),
            detail: "exporting is supported on x86-64 Linux only (the FMU's binaries/linux64)"
                .into(),
        });
    }
    let p = sei_ibr::parse_ibr(text).map_err(|e| input(e.to_string()))?;
    if let sei_ibr::IbrParams::Gfm(g) = &p {
        if g.power_control == sei_ibr::params::PowerControl::Angle {
            return Err(input(
                "power_control: the angle droop needs the common (GPS) angle reference, which an FMU's own-frame d-q port does not carry; export the frequency droop".into(),
            ));
        }
    }
    // The payload: the parameter file, minified (its meaning, not its layout).
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| input(e.to_string()))?;
    let payload = sei_ibr::fmu::payload(port, audience, value.to_string().as_bytes()).ok_or_else(|| Error::Usage {
        flag: "--for".into(),
        detail: "the three-phase port is co-simulation only, for an operator: nothing is certified on it (certify the d-q port)".into(),
    })?;
    let mut lib = std::fs::read(library).map_err(|e| Error::Read {
        path: library.to_path_buf(),
        detail: e.to_string(),
    })?;
    let lib_err = |detail: &str| Error::Input {
        path: library.to_path_buf(),
        detail: detail.to_string(),
    };
    let at = embed::find(&lib)
        .ok_or_else(|| lib_err("not the FMU template: it has no parameter slot (or several)"))?;
    let slot = lib
        .get(at..at + embed::SLOT_LEN)
        .ok_or_else(|| lib_err("the parameter slot is cut short"))?;
    if !embed::is_template(slot) {
        return Err(lib_err("this library is already an exported FMU's (its slot holds parameters); use the template"));
    }
    let filled = embed::encode(&payload).ok_or_else(|| {
        input(format!(
            "the parameter file is {} bytes minified; the slot holds {}",
            payload.len(),
            embed::SLOT_LEN - embed::HEADER_LEN
        ))
    })?;
    lib[at..at + embed::SLOT_LEN].copy_from_slice(&filled);
    let name = model_name.or(p.name()).unwrap_or(match p {
        sei_ibr::IbrParams::Gfm(_) => "GFM inverter",
        sei_ibr::IbrParams::Gfl(_) => "GFL inverter",
    });
    let md = sei_ibr::fmu::model_description(&p, name, &embed::token(&payload), port, audience);
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let zerr = |e: String| Error::Model {
        path: ibr.to_path_buf(),
        detail: format!("writing the FMU archive: {e}"),
    };
    zip.start_file("modelDescription.xml", opts)
        .map_err(|e| zerr(e.to_string()))?;
    zip.write_all(md.as_bytes())
        .map_err(|e| zerr(e.to_string()))?;
    zip.start_file(
        format!("binaries/linux64/{}.so", sei_ibr::fmu::MODEL_IDENTIFIER),
        opts,
    )
    .map_err(|e| zerr(e.to_string()))?;
    zip.write_all(&lib).map_err(|e| zerr(e.to_string()))?;
    let cursor = zip.finish().map_err(|e| zerr(e.to_string()))?;
    Ok(cursor.into_inner())
}
