//! Cleaning up what processes of an earlier run left behind in a domain.

use std::path::Path;

use iceoryx2::node::NodeState;
use iceoryx2::prelude::*;

use super::services::Ipc;
use crate::domain::Domain;

/// Removes what dead processes of this domain left behind (a launcher or stage
/// killed with SIGKILL). Returns how many dead nodes were cleaned.
pub fn remove_stale_resources(domain: &Domain) -> usize {
    let config = domain.iceoryx2_config();
    let mut dead = Vec::new();
    let _ = Node::<Ipc>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            dead.push(view);
        }
        CallbackProgression::Continue
    });
    let cleaned = dead
        .into_iter()
        .filter(|view| view.clone().try_remove_stale_resources().is_ok())
        .count();
    cleaned
        + remove_orphaned_node_dirs(&config.global.node_dir().to_string(), &domain.file_prefix())
}

/// iceoryx2 finds nodes by their monitor file. A node directory whose monitor is
/// gone but whose details file is not (seen after a stage was stopped by its
/// launcher's death under load) is invisible to it and would stay forever. Such a
/// directory is removed once the process its details name has exited; one that
/// still holds port or service tags is left to iceoryx2, since removing the tags
/// alone would leave the services' records of its ports behind.
fn remove_orphaned_node_dirs(node_dir: &str, prefix: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(node_dir) else {
        return 0;
    };
    let details_name = format!("{prefix}node.details");
    entries
        .flatten()
        .filter(|e| {
            let id = e.file_name().to_string_lossy().to_string();
            id.parse::<u128>().is_ok()
                && !Path::new(node_dir)
                    .join(format!("{prefix}{id}.node_monitor"))
                    .exists()
        })
        .filter(|e| {
            let files: Vec<_> = std::fs::read_dir(e.path())
                .into_iter()
                .flatten()
                .flatten()
                .map(|f| f.file_name().to_string_lossy().to_string())
                .collect();
            files == [details_name.as_str()]
        })
        .filter(|e| {
            owner_pid(&e.path().join(&details_name)).is_some_and(|pid| !process_exists(pid))
        })
        .filter(|e| {
            std::fs::remove_file(e.path().join(&details_name)).is_ok()
                && std::fs::remove_dir(e.path()).is_ok()
        })
        .count()
}

/// The `process` a node's details file names (it is TOML).
fn owner_pid(details: &Path) -> Option<i32> {
    let text = std::fs::read_to_string(details).ok()?;
    let table: toml::Table = text.parse().ok()?;
    i32::try_from(table.get("process")?.as_integer()?).ok()
}

fn process_exists(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists; EPERM means it does.
    let rc = unsafe { libc::kill(pid, 0) };
    rc == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn orphan(root: &Path, prefix: &str, id: &str, pid: i64, extra: &[&str]) -> std::path::PathBuf {
        let dir = root.join(id);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(
            dir.join(format!("{prefix}node.details")),
            format!("executable = \"x\"\nprocess = {pid}\nname = \"source\"\n"),
        )
        .unwrap();
        for f in extra {
            std::fs::write(dir.join(f), "").unwrap();
        }
        dir
    }

    #[test]
    fn only_monitorless_details_of_exited_processes_are_removed() {
        let root = std::env::temp_dir().join(format!("pyl-stale-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let prefix = "pyl_t_";
        // pid_max is at most 2^22 on Linux: this process cannot exist.
        let gone = orphan(&root, prefix, "111", 1 << 23, &[]);
        let running = orphan(&root, prefix, "222", std::process::id().into(), &[]);
        let tagged = orphan(&root, prefix, "333", 1 << 23, &["pyl_t_1.port_tag"]);
        let monitored = orphan(&root, prefix, "444", 1 << 23, &[]);
        std::fs::write(root.join("pyl_t_444.node_monitor"), "").unwrap();
        let other_domain = orphan(&root, "pyl_u_", "555", 1 << 23, &[]);

        let removed = remove_orphaned_node_dirs(&root.to_string_lossy(), prefix);

        assert_eq!(removed, 1);
        assert!(!gone.exists());
        for kept in [running, tagged, monitored, other_domain] {
            assert!(kept.exists(), "{} was removed", kept.display());
        }
        std::fs::remove_dir_all(&root).unwrap();
    }
}
