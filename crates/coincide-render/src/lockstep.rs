//! One backend shared by many threads in lockstep, the pattern of vectorized
//! environments (EnvPool, Isaac Gym, gymnasium's vector environments): a study keeps many
//! runs going, each on a thread of its own, and every round each run's pending batch is
//! gathered, the backend answers all of them in one call (one dispatch on the GPU), and
//! each run gets its share. A round closes when every client still registered has
//! submitted; a client that leaves (its thread's runs are over) closes the round it was
//! holding up. The thread whose batch completes a round makes the call.

use std::collections::HashMap;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};

use coincide_sensor::{SensorConfig, SensorPose};

use crate::client::{LockstepClient, Shared};
use crate::{FluxBackend, PreparedScene, RenderError};

/// The shared backend and its round.
pub struct Lockstep {
    state: Mutex<State>,
    answered: Condvar,
}

impl std::fmt::Debug for Lockstep {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Lockstep").finish_non_exhaustive()
    }
}

struct State {
    backend: FluxBackend,
    scenes: Vec<PreparedScene>,
    clients: usize,
    pending: Vec<Pending>,
    answers: HashMap<u64, Result<Vec<f64>, String>>,
    next_ticket: u64,
    rounds: u64,
    poses: u64,
}

struct Pending {
    ticket: u64,
    scene: usize,
    config: SensorConfig,
    poses: Vec<SensorPose>,
}

impl Lockstep {
    /// `backend` with its prepared `scenes` shared by `clients` handles.
    pub fn new(
        backend: FluxBackend,
        scenes: Vec<PreparedScene>,
        clients: usize,
    ) -> (Arc<Self>, Vec<LockstepClient>) {
        let (name, adapter) = (backend.name(), backend.adapter().cloned());
        let shared = Arc::new(Self {
            state: Mutex::new(State {
                backend,
                scenes,
                clients,
                pending: Vec::new(),
                answers: HashMap::new(),
                next_ticket: 0,
                rounds: 0,
                poses: 0,
            }),
            answered: Condvar::new(),
        });
        let handles = (0..clients)
            .map(|_| LockstepClient {
                shared: shared.clone() as Arc<dyn Shared>,
                name,
                adapter: adapter.clone(),
            })
            .collect();
        (shared, handles)
    }

    /// Rounds answered so far, and the poses they held.
    pub fn rounds(&self) -> (u64, u64) {
        let s = self.lock();
        (s.rounds, s.poses)
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl State {
    /// Answers every pending batch: one backend call per (scene, configuration), the
    /// batches in the order they came.
    fn round(&mut self) {
        let pending = std::mem::take(&mut self.pending);
        let mut groups: Vec<(usize, SensorConfig, Vec<usize>)> = Vec::new();
        for (k, p) in pending.iter().enumerate() {
            match groups
                .iter_mut()
                .find(|(s, c, _)| *s == p.scene && *c == p.config)
            {
                Some((_, _, members)) => members.push(k),
                None => groups.push((p.scene, p.config.clone(), vec![k])),
            }
        }
        for (scene, config, members) in groups {
            let poses: Vec<SensorPose> = members
                .iter()
                .flat_map(|&k| pending[k].poses.iter().copied())
                .collect();
            self.poses += poses.len() as u64;
            let answer = match self.scenes.get(scene) {
                Some(s) => self
                    .backend
                    .flux(&config, s, &poses)
                    .map_err(|e| e.to_string()),
                None => Err(format!("no scene {scene} in the lockstep backend")),
            };
            let mut at = 0;
            for &k in &members {
                let n = pending[k].poses.len();
                let share = answer
                    .as_ref()
                    .map(|f| f[at..at + n].to_vec())
                    .map_err(Clone::clone);
                at += n;
                self.answers.insert(pending[k].ticket, share);
            }
        }
        self.rounds += 1;
    }
}

impl Shared for Lockstep {
    /// The flux at `poses` over scene `scene`, answered in the round that every client
    /// joins.
    fn flux(
        &self,
        scene: usize,
        config: &SensorConfig,
        poses: &[SensorPose],
    ) -> Result<Vec<f64>, RenderError> {
        let shared = self;
        let mut s = shared.lock();
        let ticket = s.next_ticket;
        s.next_ticket += 1;
        s.pending.push(Pending {
            ticket,
            scene,
            config: config.clone(),
            poses: poses.to_vec(),
        });
        if s.pending.len() >= s.clients {
            s.round();
            shared.answered.notify_all();
        }
        loop {
            if let Some(answer) = s.answers.remove(&ticket) {
                return answer.map_err(|message| RenderError::Gpu {
                    during: "a lockstep round".into(),
                    message,
                });
            }
            s = shared.answered.wait(s).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// How the shared backend evaluates scene `scene`, in words.
    fn method(&self, config: &SensorConfig, scene: usize) -> String {
        let mut s = self.lock();
        let State {
            backend, scenes, ..
        } = &mut *s;
        match scenes.get(scene) {
            Some(p) => format!("{}, in lockstep", backend.method(config, p)),
            None => "in lockstep".into(),
        }
    }

    /// A client leaves: the round it held up can close now.
    fn leave(&self) {
        let mut s = self.lock();
        s.clients -= 1;
        if s.clients > 0 && !s.pending.is_empty() && s.pending.len() >= s.clients {
            s.round();
            self.answered.notify_all();
        }
    }
}
