//! [`Background`]: a [`Recording`] written by a thread of its own, so the tick loop only
//! hands over the data it already holds (poses, links, rows) and never encodes or
//! compresses a message.
//!
//! The thread takes the calls in the order they were made and makes them on the
//! recording, so the file is byte for byte the one [`Recording`] writes itself; a chunk
//! is still written out every [`crate::mcap::FLUSH_EVERY_S`] of sim time, so a world-sim
//! killed half-way leaves every complete chunk readable (and loses, besides the chunk
//! under way, only what was still queued: at most [`QUEUE`] calls).

use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::thread::JoinHandle;

use fluidswarm_world::geometry::Shape;
use fluidswarm_world::terrain::Terrain;

use crate::mcap::{Level, RecordError, Recording};
use crate::scene::RobotPose;

/// Calls queued for the thread at most; a tick loop that runs ahead of it waits.
pub const QUEUE: usize = 1024;

/// One call of [`Recording`], with the data it owns.
enum Call {
    Robots(f64, Vec<RobotPose>),
    Links(f64, Vec<(u32, u32)>),
    Obstacles(f64, Vec<Shape>),
    Terrain(f64, Box<Terrain>, Vec<bool>),
    Metrics(f64, Vec<f64>),
    Event(f64, Level, String, String),
    Params(f64, u32, u64),
    Applied(f64, u32, u32, u64),
}

impl Call {
    fn on(self, rec: &mut Recording) -> Result<(), RecordError> {
        match self {
            Call::Robots(t, robots) => return rec.robots(t, &robots),
            Call::Links(t, heard) => rec.links(t, &heard),
            Call::Obstacles(t, shapes) => rec.obstacles(t, &shapes),
            Call::Terrain(t, terrain, slope) => rec.terrain(t, &terrain, &slope),
            Call::Metrics(t, values) => rec.metrics(t, &values),
            Call::Event(t, level, name, text) => rec.event(t, level, &name, &text),
            Call::Params(t, epoch, version) => rec.params(t, epoch, version),
            Call::Applied(t, id, epoch, version) => rec.applied(t, id, epoch, version),
        }
        Ok(())
    }
}

/// A recording on a writer thread. Dropping it finishes the file, as [`Self::close`]
/// does, but without the error.
pub struct Background {
    path: PathBuf,
    tx: Option<SyncSender<Call>>,
    thread: Option<JoinHandle<Result<(), RecordError>>>,
}

impl std::fmt::Debug for Background {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Background")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

/// Make the calls until the sender is gone, then finish the file. The first error is
/// kept (and the calls after it still made: the chunks before it are whole).
fn write(mut rec: Recording, rx: Receiver<Call>) -> Result<(), RecordError> {
    let mut first = None;
    for call in rx {
        let r = call.on(&mut rec);
        if let Err(e) = r {
            first.get_or_insert(e);
        }
    }
    let closed = rec.close();
    first.map_or(closed, Err)
}

impl Background {
    /// Hand `rec` to a thread of its own.
    pub fn start(rec: Recording) -> Result<Background, RecordError> {
        let path = rec.path().to_path_buf();
        let (tx, rx) = sync_channel(QUEUE);
        let thread = std::thread::Builder::new()
            .name("run.mcap".into())
            .spawn(move || write(rec, rx))
            .map_err(|source| RecordError::Thread {
                path: path.clone(),
                source,
            })?;
        Ok(Background {
            path,
            tx: Some(tx),
            thread: Some(thread),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Queue a call; a thread that is gone reports why at [`Self::close`].
    fn call(&self, c: Call) {
        if let Some(tx) = &self.tx {
            // A send fails only when the thread ended (it panicked): close says so.
            let _ = tx.send(c);
        }
    }

    /// [`Recording::robots`].
    pub fn robots(&self, t: f64, robots: Vec<RobotPose>) {
        self.call(Call::Robots(t, robots));
    }

    /// [`Recording::links`].
    pub fn links(&self, t: f64, heard: Vec<(u32, u32)>) {
        self.call(Call::Links(t, heard));
    }

    /// [`Recording::obstacles`].
    pub fn obstacles(&self, t: f64, shapes: Vec<Shape>) {
        self.call(Call::Obstacles(t, shapes));
    }

    /// [`Recording::terrain`].
    pub fn terrain(&self, t: f64, terrain: &Terrain, slope: Vec<bool>) {
        self.call(Call::Terrain(t, Box::new(terrain.clone()), slope));
    }

    /// [`Recording::metrics`].
    pub fn metrics(&self, t: f64, values: Vec<f64>) {
        self.call(Call::Metrics(t, values));
    }

    /// [`Recording::event`].
    pub fn event(&self, t: f64, level: Level, name: &str, message: &str) {
        self.call(Call::Event(t, level, name.to_string(), message.to_string()));
    }

    /// [`Recording::params`].
    pub fn params(&self, t: f64, epoch: u32, version: u64) {
        self.call(Call::Params(t, epoch, version));
    }

    /// [`Recording::applied`].
    pub fn applied(&self, t: f64, id: u32, epoch: u32, version: u64) {
        self.call(Call::Applied(t, id, epoch, version));
    }

    /// Wait for every queued call, finish the file, and say what went wrong first.
    pub fn close(mut self) -> Result<(), RecordError> {
        self.finish()
    }

    fn finish(&mut self) -> Result<(), RecordError> {
        drop(self.tx.take());
        match self.thread.take().map(JoinHandle::join) {
            None => Ok(()),
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(RecordError::Panicked {
                path: self.path.clone(),
            }),
        }
    }
}

impl Drop for Background {
    fn drop(&mut self) {
        let _ = self.finish();
    }
}
