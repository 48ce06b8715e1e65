//! Evaluation rounds: many sequential algorithms advanced together, so that their propagations
//! run through the lane-parallel integrator in large batches.
//!
//! A corrector or a continuation walk is a loop of propagations, each depending on the last.
//! Written as an `async fn` that awaits [`Rounds::eval`] (the residual and Jacobian at a point)
//! and [`Rounds::describe`] (the full description of a converged point), it reads as the plain
//! loop; [`Rounds::run`] polls every task until each waits for an answer, then answers the
//! whole round at once — the evaluations through the batched integrator in chunks on the
//! current thread pool ([`Engine::Batched`]) or one by one in parallel with the scalar one
//! ([`Engine::Scalar`]), the descriptions in parallel — and polls again.
//!
//! NOTE: determinism. A task's answers depend on its own requests only: the batched
//! integrator never mixes lanes (`moonhop_core::batch`), so neither the other requests of a
//! round nor the number of threads change a result. Tasks are polled in a fixed order and
//! every task's requests enter the round in the order it made them.

use crate::report::Report;
use crate::residual::{Eval, evaluate, evaluate_many};
use crate::transfer::{Transfer, describe, describe_many};
use moonhop_core::{Departure, Tolerances};
use rayon::prelude::*;
use std::cell::RefCell;
use std::future::Future;
use std::pin::Pin;
use std::task::{Context, Poll, Waker};

/// How a round's propagations run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Engine {
    /// The lane-parallel integrator (`moonhop_core::batch`): several times faster per core
    /// when rounds are large; results agree with the scalar one to integration accuracy, and
    /// are reproducible on one machine (its instruction set decides the rounding).
    #[default]
    Batched,
    /// The scalar integrator, one propagation per request (bit-for-bit reproducible across
    /// machines).
    Scalar,
}

impl Engine {
    /// `batched` or `scalar`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Batched => "batched",
            Self::Scalar => "scalar",
        }
    }
}

/// A boxed task of a round.
pub type Task<'a, T> = Pin<Box<dyn Future<Output = T> + 'a>>;

#[derive(Default)]
struct Queue {
    round: u64,
    answered: Answered,
    evals: Vec<(Departure, f64)>,
    descs: Vec<(Departure, Report, f64)>,
    eval_out: Vec<Option<Option<Eval>>>,
    desc_out: Vec<Option<Option<Transfer>>>,
}

/// How many requests a run has answered, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Answered {
    /// Rounds.
    pub rounds: u64,
    /// Evaluations (residual and Jacobian): the propagations of corrections and continuation.
    pub evals: u64,
    /// Descriptions: one propagation with events per row.
    pub descriptions: u64,
}

/// Names a file to which every round appends one line, for profiling a build
/// (`benches/round_profile.py`): its evaluations, its descriptions, the seconds spent gathering
/// it (polling the tasks, which includes the seed scans they run) and answering it. Unset: no log.
pub const ROUND_LOG_ENV: &str = "MOONHOP_ROUND_LOG";

struct RoundLog {
    file: std::io::BufWriter<std::fs::File>,
    last: std::time::Instant,
}

/// The shared queue of one run: requests of the round being gathered, answers of the last.
pub struct Rounds {
    engine: Engine,
    tol: Tolerances,
    queue: RefCell<Queue>,
    log: RefCell<Option<RoundLog>>,
}

impl Rounds {
    /// Rounds whose propagations use `tol` and `engine`.
    pub fn new(engine: Engine, tol: Tolerances) -> Self {
        let log = std::env::var_os(ROUND_LOG_ENV)
            .and_then(|p| std::fs::OpenOptions::new().create(true).append(true).open(p).ok())
            .map(|f| RoundLog { file: std::io::BufWriter::new(f), last: std::time::Instant::now() });
        Self { engine, tol, queue: RefCell::new(Queue::default()), log: RefCell::new(log) }
    }

    /// The engine of the propagations.
    pub fn engine(&self) -> Engine {
        self.engine
    }

    /// What this run has answered so far.
    pub fn answered(&self) -> Answered {
        self.queue.borrow().answered
    }

    /// The integration tolerances of every request.
    pub fn tol(&self) -> &Tolerances {
        &self.tol
    }

    /// The residual and Jacobian of a departure at a TOF (`None` when the propagation fails).
    pub(crate) fn eval(&self, dep: Departure, tof_s: f64) -> impl Future<Output = Option<Eval>> + '_ {
        Ask { rounds: self, req: Some((dep, tof_s)), ticket: None, lists: eval_lists }
    }

    /// [`describe`] of a corrected transfer (`None` when its propagation fails).
    pub fn describe(&self, dep: Departure, report: Report, impact_radius_km: f64) -> impl Future<Output = Option<Transfer>> + '_ {
        Ask { rounds: self, req: Some((dep, report, impact_radius_km)), ticket: None, lists: desc_lists }
    }

    /// Runs one task to its end.
    pub fn block_on<'a, T: 'a>(&'a self, task: impl Future<Output = T> + 'a) -> T {
        let mut out = None;
        self.run(vec![Box::pin(task)], |_, v| out = Some(v));
        out.expect("a finished task has a value")
    }

    /// Runs every task to its end, calling `done(k, value)` as task `k` finishes (on this
    /// thread, in the order they finish, which is deterministic).
    pub fn run<'a, T: 'a>(&'a self, tasks: Vec<Task<'a, T>>, done: impl FnMut(usize, T)) {
        let n = tasks.len();
        self.run_at_most(tasks, n, done);
    }

    /// As [`Self::run`] with at most `max_live` tasks under way: the others start in order as
    /// tasks finish (so that, in a build, work items finish one after another and their parts
    /// are saved, instead of all at the end). A task's values do not depend on which tasks run
    /// alongside it.
    pub fn run_at_most<'a, T: 'a>(&'a self, tasks: Vec<Task<'a, T>>, max_live: usize, mut done: impl FnMut(usize, T)) {
        let mut tasks: Vec<Option<Task<'a, T>>> = tasks.into_iter().map(Some).collect();
        let mut cx = Context::from_waker(Waker::noop());
        let mut started = max_live.max(1).min(tasks.len());
        loop {
            let mut live = false;
            let mut k = 0;
            while k < started {
                let slot = &mut tasks[k];
                if let Some(t) = slot {
                    match t.as_mut().poll(&mut cx) {
                        Poll::Ready(v) => {
                            *slot = None;
                            done(k, v);
                            // The next waiting task starts in this same pass.
                            started = (started + 1).min(tasks.len());
                        }
                        Poll::Pending => live = true,
                    }
                }
                k += 1;
            }
            if !live {
                if started == tasks.len() {
                    return;
                }
                continue;
            }
            self.answer_round();
        }
    }

    /// Answers every request gathered since the last round.
    fn answer_round(&self) {
        let gathered = std::time::Instant::now();
        let (evals, descs) = {
            let mut q = self.queue.borrow_mut();
            (std::mem::take(&mut q.evals), std::mem::take(&mut q.descs))
        };
        assert!(!evals.is_empty() || !descs.is_empty(), "every pending task waits for an answer of this module");
        let tol = &self.tol;
        // Both kinds at once on the pool, so that neither's last chunks leave threads idle.
        let (eval_out, desc_out): (Vec<Option<Eval>>, Vec<Option<Transfer>>) = match self.engine {
            Engine::Batched => rayon::join(|| evaluate_many(&evals, tol), || describe_many(&descs, tol)),
            Engine::Scalar => rayon::join(
                || evals.par_iter().map(|(d, t)| evaluate(d, *t, tol)).collect(),
                || descs.par_iter().map(|(d, r, imp)| describe(d, r, tol, *imp)).collect(),
            ),
        };
        if let Some(log) = self.log.borrow_mut().as_mut() {
            use std::io::Write;
            let now = std::time::Instant::now();
            let (gather_s, answer_s) = ((gathered - log.last).as_secs_f64(), (now - gathered).as_secs_f64());
            // A profile only: a failed write loses lines of the log, never the build.
            let _ = writeln!(log.file, "{} {} {gather_s:.6} {answer_s:.6}", eval_out.len(), desc_out.len());
            log.last = now;
        }
        let mut q = self.queue.borrow_mut();
        q.round += 1;
        q.answered.rounds += 1;
        q.answered.evals += eval_out.len() as u64;
        q.answered.descriptions += desc_out.len() as u64;
        q.eval_out = eval_out.into_iter().map(Some).collect();
        q.desc_out = desc_out.into_iter().map(Some).collect();
    }
}

/// The request list and the answer list of one kind of request.
type Lists<'q, Req, Out> = (&'q mut Vec<Req>, &'q mut Vec<Option<Out>>);

fn eval_lists(q: &mut Queue) -> Lists<'_, (Departure, f64), Option<Eval>> {
    (&mut q.evals, &mut q.eval_out)
}

fn desc_lists(q: &mut Queue) -> Lists<'_, (Departure, Report, f64), Option<Transfer>> {
    (&mut q.descs, &mut q.desc_out)
}

/// One request: queued at its first poll, answered at the first poll after its round.
struct Ask<'a, Req, Out> {
    rounds: &'a Rounds,
    req: Option<Req>,
    ticket: Option<(u64, usize)>,
    lists: fn(&mut Queue) -> Lists<'_, Req, Out>,
}

impl<Req: Unpin, Out: Unpin> Future for Ask<'_, Req, Out> {
    type Output = Out;

    fn poll(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<Out> {
        let this = self.get_mut();
        let mut q = this.rounds.queue.borrow_mut();
        let round = q.round;
        match this.ticket {
            None => {
                let (reqs, _) = (this.lists)(&mut q);
                reqs.push(this.req.take().expect("queued once"));
                let index = reqs.len() - 1;
                this.ticket = Some((round, index));
                Poll::Pending
            }
            Some((asked, _)) if asked == round => Poll::Pending,
            Some((asked, index)) => {
                assert_eq!(round, asked + 1, "an answer is taken in the round after it was asked for");
                let (_, outs) = (this.lists)(&mut q);
                Poll::Ready(outs[index].take().expect("answered once"))
            }
        }
    }
}

/// Two futures of different types advanced together; both values.
pub async fn join2<A, B>(a: impl Future<Output = A>, b: impl Future<Output = B>) -> (A, B) {
    let (mut a, mut b) = (std::pin::pin!(a), std::pin::pin!(b));
    let (mut va, mut vb) = (None, None);
    std::future::poll_fn(|cx| {
        if va.is_none()
            && let Poll::Ready(v) = a.as_mut().poll(cx)
        {
            va = Some(v);
        }
        if vb.is_none()
            && let Poll::Ready(v) = b.as_mut().poll(cx)
        {
            vb = Some(v);
        }
        match (va.take(), vb.take()) {
            (Some(x), Some(y)) => Poll::Ready((x, y)),
            (x, y) => {
                (va, vb) = (x, y);
                Poll::Pending
            }
        }
    })
    .await
}

/// Every future of `futs`, advanced together; their values in order.
pub fn join_all<'a, T: Unpin + 'a>(futs: Vec<Task<'a, T>>) -> impl Future<Output = Vec<T>> + 'a {
    JoinAll { futs: futs.into_iter().map(Some).collect(), out: Vec::new() }
}

struct JoinAll<'a, T> {
    futs: Vec<Option<Task<'a, T>>>,
    out: Vec<Option<T>>,
}

impl<T: Unpin> Future for JoinAll<'_, T> {
    type Output = Vec<T>;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Vec<T>> {
        let this = self.get_mut();
        if this.out.is_empty() {
            this.out = (0..this.futs.len()).map(|_| None).collect();
        }
        let mut pending = false;
        for (slot, out) in this.futs.iter_mut().zip(this.out.iter_mut()) {
            if let Some(f) = slot {
                match f.as_mut().poll(cx) {
                    Poll::Ready(v) => {
                        *out = Some(v);
                        *slot = None;
                    }
                    Poll::Pending => pending = true,
                }
            }
        }
        if pending {
            return Poll::Pending;
        }
        Poll::Ready(this.out.iter_mut().map(|o| o.take().expect("every future finished")).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use moonhop_core::Subscript;

    /// Two chains of dependent evaluations of different lengths, run together in rounds, give
    /// what each gives alone, with either engine (the batched one to integration accuracy of the
    /// scalar, its own results exactly).
    #[test]
    fn tasks_run_together_give_what_each_gives_alone() {
        let tol = Tolerances::default();
        fn chain(r: &Rounds, n: usize, lat: f64) -> impl Future<Output = Vec<[f64; 2]>> + '_ {
            let dep = Departure::new(1.0, 0.3, Subscript::Outward, lat).unwrap();
            async move {
                let mut tof = 20.0 * 86_400.0;
                let mut out = Vec::new();
                for _ in 0..n {
                    let e = r.eval(dep, tof).await.expect("propagates");
                    out.push(e.f);
                    tof += 1e-3 * e.f[0].abs().min(1e5);
                }
                out
            }
        }
        for engine in [Engine::Scalar, Engine::Batched] {
            let r = Rounds::new(engine, tol);
            let alone_a = r.block_on(chain(&r, 3, 0.1));
            let alone_b = r.block_on(chain(&r, 5, -0.2));
            let mut got: Vec<Option<Vec<[f64; 2]>>> = vec![None, None];
            let r = Rounds::new(engine, tol);
            r.run(vec![Box::pin(chain(&r, 3, 0.1)), Box::pin(chain(&r, 5, -0.2))], |k, v| got[k] = Some(v));
            assert_eq!(got[0].as_ref().unwrap(), &alone_a, "{engine:?}");
            assert_eq!(got[1].as_ref().unwrap(), &alone_b, "{engine:?}");
            // At most one or two under way: the same values; with one, they finish in order.
            for max_live in [1, 2] {
                let mut got: Vec<(usize, Vec<[f64; 2]>)> = Vec::new();
                let tasks: Vec<Task<'_, Vec<[f64; 2]>>> =
                    vec![Box::pin(chain(&r, 5, -0.2)), Box::pin(chain(&r, 3, 0.1)), Box::pin(chain(&r, 4, -0.2))];
                r.run_at_most(tasks, max_live, |k, v| got.push((k, v)));
                if max_live == 1 {
                    assert_eq!(got.iter().map(|g| g.0).collect::<Vec<_>>(), vec![0, 1, 2]);
                }
                got.sort_by_key(|g| g.0);
                assert_eq!(got[0].1, alone_b, "{engine:?} max_live {max_live}");
                assert_eq!(got[1].1, alone_a, "{engine:?} max_live {max_live}");
                assert_eq!(got[2].1[..], alone_b[..4], "{engine:?} max_live {max_live}");
            }
        }
    }
}
