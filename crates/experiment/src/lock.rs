//! One runner per run folder: an advisory `flock` on `<run>.lock` beside the folder. The kernel
//! drops the lock when its holder dies however it dies, so a crashed runner's lock is taken over
//! at once; the file names the holder's pid and host for the message a refused runner prints.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::Path;

use anyhow::{Context, Result};

pub struct RunLock {
    file: File,
}

impl RunLock {
    /// Takes the lock, or returns who holds it (`pid N on HOST`).
    pub fn try_acquire(path: &Path) -> Result<Result<RunLock, String>> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(|| format!("cannot open lock file {}", path.display()))?;
        // SAFETY: flock on a file descriptor this function owns; no memory is passed.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                return Ok(Err(if holder.is_empty() {
                    "another runner".to_string()
                } else {
                    holder.to_string()
                }));
            }
            return Err(err).with_context(|| format!("cannot lock {}", path.display()));
        }
        file.set_len(0)?;
        file.rewind()?;
        writeln!(file, "pid {} on {}", std::process::id(), hostname())?;
        file.flush()?;
        Ok(Ok(RunLock { file }))
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // The file stays: deleting a lock file races with a runner that has just opened it.
        let _ = self.file.set_len(0);
        // SAFETY: as above; closing the file would release it too.
        unsafe { libc::flock(self.file.as_raw_fd(), libc::LOCK_UN) };
    }
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "this host".to_string())
}
