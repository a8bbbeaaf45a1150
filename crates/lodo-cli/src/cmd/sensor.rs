//! `--sensor NAME|auto` of `lodo odometry` and `lodo preprocess`: the LiDAR model of the MKP front end's range
//! image, a built-in one (`lodo_range::Sensor`) or, with `auto`, one fitted to the first scans
//! (`lodo_range::Sensor::fit_from_scans`; docs/sensors.md).

use anyhow::{Context, Result};
use lodo_mkp::Sensor;

/// The `--sensor` value that fits the model to the scans.
pub const AUTO: &str = "auto";

/// Scans `auto` fits to (fewer when the run has fewer).
pub const FIT_SCANS: usize = 3;

/// The model `name` asks for: a built-in one by name, or with [`AUTO`] one fitted to the first [`FIT_SCANS`] of
/// `n_scans` scans (`read(i)` gives scan `i`'s points; `label` names them in messages), which is printed.
pub fn choose(
    name: &str,
    n_scans: usize,
    mut read: impl FnMut(usize) -> Result<Vec<[f32; 4]>>,
    label: &str,
) -> Result<Sensor> {
    if !name.eq_ignore_ascii_case(AUTO) {
        return Sensor::by_name(name).map_err(|e| anyhow::anyhow!("--sensor: {e}, or {AUTO}"));
    }
    let k = n_scans.min(FIT_SCANS);
    let scans: Vec<Vec<[f32; 4]>> = (0..k)
        .map(&mut read)
        .collect::<Result<_>>()
        .with_context(|| format!("--sensor auto: reading {label}"))?;
    let refs: Vec<&[[f32; 4]]> = scans.iter().map(Vec::as_slice).collect();
    let fitted = Sensor::fit_from_scans(&refs, &lodo_range::AutoFitConfig::default()).with_context(|| {
        format!(
            "--sensor auto: fitting the range image to the first {k} scans of {label} (name the sensor with \
             --sensor {})",
            Sensor::names()
        )
    })?;
    eprintln!("lodo: --sensor auto, fitted to the first {k} scans of {label}: {fitted}");
    Ok(fitted.sensor)
}
