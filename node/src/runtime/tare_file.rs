//! The last bias this node's tare learned, kept across restarts
//! (`node.tare_file`): the safety reflex's provisional bias starts from it
//! at the next start-up, so that a hand on the shell then moves the
//! untared force threshold by at most `tare.provisional_max_n` plus the
//! drift since it was saved, whatever the sensors' own bias.
//!
//! The file is JSON, written once a touch has confirmed the tare (a
//! provisional one may hold a load that was on the shell at start-up),
//! then whenever the bias moved (re-zeros, drift; at most every
//! [`SAVE_EVERY_S`], and at shutdown), on its own thread,
//! atomically (a temporary file renamed over it). It holds what it was
//! learned for (the sensors' section, the shell's mass and centre of mass,
//! the calibration file): a file made for other sensors is ignored, said
//! once. An unreadable file is ignored too, with why: the stops run
//! without it, on a provisional bias bounded from zero.

use haptic_core::config::{NodeConfig, SensorsConfig};
use haptic_core::math::Vec3;
use haptic_core::sensors::Wrench;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::mpsc;

/// A learned bias is saved at most this often, s.
pub const SAVE_EVERY_S: f64 = 10.0;

/// The file's contents.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TareFile {
    pub schema: u32,
    pub robot_id: String,
    /// What the bias was learned for.
    pub sensors: SensorsConfig,
    pub mass_kg: f64,
    pub center_of_mass_m: [f64; 3],
    pub calibration_file: Option<String>,
    /// The bias: force N, moment N m (after the shell's weight).
    pub bias_force_n: [f64; 3],
    pub bias_moment_nm: [f64; 3],
    /// When it was saved, Unix seconds.
    pub saved_s: f64,
}

const SCHEMA: u32 = 1;

impl TareFile {
    /// The record of `bias` learned under `config`.
    pub fn new(config: &NodeConfig, bias: &Wrench, saved_s: f64) -> TareFile {
        TareFile {
            schema: SCHEMA,
            robot_id: config.node.robot_id.clone(),
            sensors: config.sensors.clone(),
            mass_kg: config.armor.mass_kg,
            center_of_mass_m: config.armor.center_of_mass_m,
            calibration_file: config.node.calibration_file.clone(),
            bias_force_n: bias.force.into(),
            bias_moment_nm: bias.moment.into(),
            saved_s,
        }
    }

    /// The bias, when the file was made for these sensors and this shell.
    pub fn bias_for(&self, config: &NodeConfig) -> Result<Wrench, String> {
        let here = TareFile::new(config, &Wrench::default(), 0.0);
        let differs = if self.schema != SCHEMA {
            Some("schema")
        } else if self.sensors != here.sensors {
            Some("sensors")
        } else if self.mass_kg != here.mass_kg || self.center_of_mass_m != here.center_of_mass_m {
            Some("armor.mass_kg or armor.center_of_mass_m")
        } else if self.calibration_file != here.calibration_file {
            Some("node.calibration_file")
        } else {
            None
        };
        if let Some(what) = differs {
            return Err(format!("it was made for another {what}"));
        }
        let finite = self
            .bias_force_n
            .iter()
            .chain(&self.bias_moment_nm)
            .all(|x| x.is_finite() && x.abs() < 1e5);
        if !finite {
            return Err("its bias is not a finite number below 1e5".into());
        }
        Ok(Wrench::new(
            Vec3::from(self.bias_force_n),
            Vec3::from(self.bias_moment_nm),
        ))
    }
}

/// Reads the last bias learned, if the file exists and fits; says why it
/// does not otherwise.
pub fn load(path: &Path, config: &NodeConfig) -> Option<Wrench> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            tracing::info!(
                "no tare file at {} yet: the first tare writes it",
                path.display()
            );
            return None;
        }
        Err(e) => {
            tracing::warn!("node.tare_file {} not read: {e}", path.display());
            return None;
        }
    };
    let file: TareFile = match serde_json::from_str(&text) {
        Ok(f) => f,
        Err(e) => {
            tracing::warn!(
                "node.tare_file {} ignored: not a tare file ({e})",
                path.display()
            );
            return None;
        }
    };
    match file.bias_for(config) {
        Ok(bias) => {
            tracing::info!(
                force_n = ?file.bias_force_n,
                saved_s = file.saved_s,
                "the provisional bias starts from the last one learned ({})",
                path.display()
            );
            Some(bias)
        }
        Err(why) => {
            tracing::warn!("node.tare_file {} ignored: {why}", path.display());
            None
        }
    }
}

/// Writes `file` to `path` atomically.
pub fn save(path: &Path, file: &TareFile) -> std::io::Result<()> {
    let json = serde_json::to_string_pretty(file).map_err(std::io::Error::other)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, json + "\n")?;
    std::fs::rename(&tmp, path)
}

/// Saves what the loop hands it on its own thread (the loop never waits
/// on a disk).
#[derive(Debug)]
pub struct Saver {
    tx: mpsc::Sender<TareFile>,
    thread: std::thread::JoinHandle<()>,
}

impl Saver {
    pub fn start(path: PathBuf) -> std::io::Result<Saver> {
        let (tx, rx) = mpsc::channel::<TareFile>();
        let thread = std::thread::Builder::new()
            .name("tare-file".into())
            .spawn(move || {
                let mut failing = false;
                // Only the newest of a burst is written.
                while let Ok(mut file) = rx.recv() {
                    while let Ok(newer) = rx.try_recv() {
                        file = newer;
                    }
                    match save(&path, &file) {
                        Ok(()) => failing = false,
                        Err(e) if !failing => {
                            failing = true;
                            tracing::warn!(
                                "the tare file {} could not be written: {e}",
                                path.display()
                            );
                        }
                        Err(_) => {}
                    }
                }
            })?;
        Ok(Saver { tx, thread })
    }

    pub fn sender(&self) -> mpsc::Sender<TareFile> {
        self.tx.clone()
    }

    /// Ends once everything handed over is written.
    pub fn finish(self) {
        drop(self.tx);
        let _ = self.thread.join();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_saved_bias_is_read_back_only_for_the_same_sensors() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tare.json");
        let config = NodeConfig::default();
        let bias = Wrench::new(Vec3::new(0.5, -0.2, 3.1), Vec3::new(0.01, 0.0, -0.02));
        save(&path, &TareFile::new(&config, &bias, 1.8e9)).unwrap();
        assert_eq!(load(&path, &config), Some(bias));
        let mut moved = config.clone();
        moved.sensors.three_axis[0].position_m[0] += 0.001;
        assert_eq!(load(&path, &moved), None);
        let file: TareFile =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(
            file.bias_for(&moved).unwrap_err(),
            "it was made for another sensors"
        );
        let mut heavier = config.clone();
        heavier.armor.mass_kg += 0.1;
        assert!(file.bias_for(&heavier).unwrap_err().contains("mass_kg"));
        // Not a tare file, or absent: nothing, no panic.
        std::fs::write(&path, "{\"schema\": 1}").unwrap();
        assert_eq!(load(&path, &config), None);
        assert_eq!(load(&dir.path().join("none.json"), &config), None);
    }

    #[test]
    fn the_saver_writes_the_newest() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tare.json");
        let config = NodeConfig::default();
        let saver = Saver::start(path.clone()).unwrap();
        let tx = saver.sender();
        for k in 0..5 {
            let b = Wrench::new(Vec3::new(f64::from(k), 0.0, 0.0), Vec3::zeros());
            tx.send(TareFile::new(&config, &b, 1.0)).unwrap();
        }
        drop(tx);
        saver.finish();
        let b = load(&path, &config).unwrap();
        assert_eq!(b.force.x, 4.0);
    }
}
