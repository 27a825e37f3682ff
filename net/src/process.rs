//! Process hygiene for the children the orchestrator starts.

/// Asks the kernel to kill this process when its parent dies, so that a killed launcher leaves
/// no orphans (`cotrack run` passes `--die-with-parent`). Returns false where unsupported.
pub fn die_with_parent() -> bool {
    #[cfg(target_os = "linux")]
    {
        let parent = nix::unistd::getppid();
        let ok = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGKILL).is_ok();
        // The parent may have died before the call: then nobody would send the signal.
        if nix::unistd::getppid() != parent {
            std::process::exit(1);
        }
        ok
    }
    #[cfg(not(target_os = "linux"))]
    {
        false
    }
}
