//! A run's own shared-memory files beside iceoryx2's (the presence table, the relay boards):
//! opened or created by whichever process comes first, at a size every process computes alike,
//! mapped read-write and shared.

use std::ffi::CString;

use crate::services::BusError;

/// A `len`-byte MAP_SHARED mapping of `/dev/shm/<name>`, created zero-filled if it does not
/// exist or is shorter. `what` names it in errors.
pub(crate) struct Mapping {
    base: *mut u8,
    len: usize,
}

// SAFETY: the pointer is to a MAP_SHARED mapping that lives until `drop` and belongs to no
// thread; what it holds is shared with other processes anyway.
unsafe impl Send for Mapping {}
// SAFETY: `Mapping` hands out only its base address; its owners decide how the memory is used.
unsafe impl Sync for Mapping {}

impl Mapping {
    pub(crate) fn open(name: &str, len: usize, what: &str) -> Result<Mapping, BusError> {
        let c_name = CString::new(format!("/{name}")).map_err(|e| BusError::new(what, e))?;
        // SAFETY: plain syscalls on a NUL-terminated name and a descriptor opened and closed here
        // (the mapping stays); the file is at least `len` bytes before it is mapped, so the whole
        // mapping is backed; `fstat` writes one `stat` into a zeroed one (a valid `stat`).
        unsafe {
            let fd = libc::shm_open(c_name.as_ptr(), libc::O_CREAT | libc::O_RDWR | libc::O_CLOEXEC, 0o600);
            if fd < 0 {
                return Err(BusError::new(what, std::io::Error::last_os_error()));
            }
            let mut stat: libc::stat = core::mem::zeroed();
            let ok = libc::fstat(fd, &mut stat) == 0
                && (stat.st_size as usize >= len || libc::ftruncate(fd, len as libc::off_t) == 0);
            let map = if ok {
                libc::mmap(
                    core::ptr::null_mut(),
                    len,
                    libc::PROT_READ | libc::PROT_WRITE,
                    libc::MAP_SHARED,
                    fd,
                    0,
                )
            } else {
                libc::MAP_FAILED
            };
            let error = std::io::Error::last_os_error();
            libc::close(fd);
            if map == libc::MAP_FAILED {
                return Err(BusError::new(what, error));
            }
            Ok(Mapping { base: map.cast(), len })
        }
    }

    /// The first byte (page-aligned).
    pub(crate) fn base(&self) -> *mut u8 {
        self.base
    }
}

impl Drop for Mapping {
    fn drop(&mut self) {
        // SAFETY: the `len`-byte mapping made in `open`, unmapped once; its owners keep no
        // reference into it beyond their own lifetime, which ends before this.
        unsafe { libc::munmap(self.base.cast(), self.len) };
    }
}
