use std::io::Write;
use std::path::Path;

use crate::{KittiError, Result};

/// Write `bytes` to `path` atomically: into `path.tmp` in the same folder, then renamed over `path`.
///
/// An interrupted process (Ctrl-C, a kill) leaves at most a `.tmp` file, never a truncated file under the final
/// name. (No fsync: this guards against interrupted runs, not power loss.)
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp_name = path.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    tmp_name.push(".tmp");
    let tmp = path.with_file_name(tmp_name);
    let write = || -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        Ok(())
    };
    write().map_err(|e| KittiError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| KittiError::io(path, e))
}
