//! The one policy for poisoned locks and panicked threads, shared by every gaitcast crate.
//!
//! - A poisoned [`Mutex`] means a thread panicked while holding it. gaitcast's locks guard
//!   plain data (queues, counters, calibration, the live-session set) whose every update is a
//!   single step, so the data is still whole: [`lock`] takes it anyway, logs the poisoning
//!   once (`tracing::error!` naming the lock) and clears the poison so the next access does
//!   not log again. Nothing is silently skipped: before this helper, some call sites dropped a
//!   frame or reported zero clients on a poisoned lock without a word.
//! - A thread that panicked is reported when it is joined: [`join`] logs the thread's name
//!   and the panic message once and returns `false`; callers decide what the failure means
//!   (for example a failed recording) but never ignore it.
//!
//! ```
//! use std::sync::Mutex;
//! let clients = Mutex::new(vec![1, 2]);
//! gaitcast_wire::sync::lock(&clients, "clients").push(3);
//! assert_eq!(gaitcast_wire::sync::lock(&clients, "clients").len(), 3);
//! ```

use std::sync::{Mutex, MutexGuard};
use std::thread::JoinHandle;

/// Locks `mutex` (named `what` in the log), recovering it if a panicking thread poisoned it.
pub fn lock<'a, T>(mutex: &'a Mutex<T>, what: &str) -> MutexGuard<'a, T> {
    match mutex.lock() {
        Ok(guard) => guard,
        Err(poisoned) => {
            tracing::error!(
                lock = what,
                "a thread panicked while holding this lock; its data is used as it was left"
            );
            mutex.clear_poison();
            poisoned.into_inner()
        }
    }
}

/// Joins `handle` (the thread's name comes from the handle); `false`, logged once with the
/// panic message, if the thread panicked.
pub fn join<T>(handle: JoinHandle<T>) -> bool {
    let name = handle.thread().name().unwrap_or("unnamed").to_string();
    match handle.join() {
        Ok(_) => true,
        Err(payload) => {
            let message = payload
                .downcast_ref::<&str>()
                .map(|s| (*s).to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a non-text panic payload".into());
            tracing::error!(thread = %name, panic = %message, "thread panicked");
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_poisoned_lock_yields_its_data_and_is_cleared() {
        let m = std::sync::Arc::new(Mutex::new(vec![1]));
        let m2 = m.clone();
        let poisoner = std::thread::Builder::new()
            .name("poisoner".into())
            .spawn(move || {
                let mut g = m2.lock().expect("first lock");
                g.push(2);
                panic!("on purpose, holding the lock");
            })
            .expect("spawn");
        assert!(!join(poisoner), "a panicked thread joins as false");
        assert!(m.is_poisoned());
        assert_eq!(
            *lock(&m, "test"),
            vec![1, 2],
            "the update before the panic is kept"
        );
        assert!(
            !m.is_poisoned(),
            "the poison is cleared after it was logged"
        );
    }

    #[test]
    fn a_thread_that_returns_joins_as_true() {
        let t = std::thread::Builder::new()
            .name("fine".into())
            .spawn(|| 5)
            .expect("spawn");
        assert!(join(t));
    }
}
