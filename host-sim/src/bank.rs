//! A robot's bank of protocol instances: every protocol configuration fed the same receptions.
//!
//! # Sensors and views
//! AN_t^k keeps exactly the buffer of AN_t with the same T_m (eviction goes by timeout and
//! ignores the mask; the mask only takes the k lowest entries out of the count). So the bank
//! runs one qs-core [`QuorumSensor`] per *timeout family* (AN, and AN_t for each distinct
//! (T_m, time base)), each with its own timeout stream, and every configuration is a *view*:
//! a family and a [`Mask`], evaluated with qs-core's own `Mask::masked` on the family's
//! buffer. For the paper's 21 configurations that is 6 sensors instead of 21. AN_t and the
//! AN_t^k of the same T_m then share their timeout draws (common random numbers): each
//! configuration's law is unchanged, their comparison is less noisy. A test checks every view
//! against a stand-alone AN_t^k sensor fed the same messages and the same stream.
//!
//! # Every G at once
//! The sender's index travels as the entry's tag (instrumentation the protocols never read).
//! Robots carry fixed random ranks; under G_j the committed robots are those with
//! rank < ceil(G_j N), nested across G, so each sender has a *G-index*, the first G_j under
//! which it is committed. An observation (once a second, and only for a family whose buffer
//! took a message since the last one) needs, for each view, the histogram of its counted
//! entries by G-index and the number of distinct senders among them (message diversity): the
//! committed count under G_j is a prefix sum of the histogram, so one buffer answers for every
//! G and every mask at once. In swarms of up to [`COUNTED_SWARM_MAX`] robots each family keeps
//! its buffer's histogram and its senders' entry counts as receptions store and evict (qs-core's
//! `Tally`), and a view takes its few masked entries out of them. In larger swarms nothing is
//! kept per sender, so that a bank stays O(B_M) whatever N is: the observation walks the
//! family's buffer once from its highest entry down, with a run-wide scratch of seen senders,
//! and reads each view at its masked count. Both give the same readings (a test checks).
//!
//! The commitment bit each message carries on the air, and hence the sensors' own committed
//! counts and [`QuorumSink::estimate`], follow the reference G (the first one); they serve the
//! robot's LED only. Every observation uses the ranks.

use std::sync::Arc;

use qs_core::behaviour::QuorumSink;
use qs_core::{
    Entry, Mask, Protocol, ProtocolConfig, QuorumEstimate, QuorumRule, QuorumSensor, RobotRng,
    Tally,
};

/// Most G values one experiment can sweep.
pub const MAX_G: usize = 31;

/// Sender index, the instrumentation tag of every stored entry.
pub type SenderTag = u16;

/// The observations' per-sender scratch, one word per robot: its G-index as the byte offset of
/// its row in the walk's one-hot table (low 16 bits: G-index x 32) and the stamp of the last
/// buffer walk that met it (high 16 bits). One load and one store per entry walked find both
/// the row to add and whether the sender is new to this walk (its stamp is below the walk's:
/// stamps only grow), and a new walk forgets every mark by taking a new stamp instead of
/// clearing the last walk's.
#[derive(Clone, Debug)]
pub struct SenderMarks {
    words: Vec<u32>,
    /// Stamp of the walk in progress (1..STAMP_LIMIT).
    stamp: u32,
}

/// Stamps are 16 bits; at the limit every mark is cleared and they start again.
const STAMP_LIMIT: u32 = 1 << 16;

/// Bytes of one G-index's row of counts (and of one-hot increments).
const ROW_BYTES: u32 = (MAX_G + 1) as u32;

impl SenderMarks {
    /// Marks for the senders whose G-indices `g_index_of` lists (each at most [`MAX_G`]).
    pub fn new(g_index_of: &[u8]) -> Self {
        SenderMarks {
            words: g_index_of
                .iter()
                .map(|&g| u32::from(g.min(MAX_G as u8)) * ROW_BYTES)
                .collect(),
            stamp: 0,
        }
    }

    /// Starts a walk: no sender is marked in it yet.
    #[inline]
    fn next_walk(&mut self) -> u32 {
        self.stamp += 1;
        if self.stamp == STAMP_LIMIT {
            self.words.iter_mut().for_each(|w| *w &= 0xffff);
            self.stamp = 1;
        }
        self.stamp
    }
}

/// The G-index of a robot of commitment rank `rank` (0..N): the first j with
/// rank < ceil(G_j N), G_j = `g_percents[j]` / 100; `g_percents.len()` if committed under none.
pub fn g_index_of_rank(rank: u16, n: u16, g_percents: &[u8]) -> u8 {
    // rank < ceil(g n / 100)  <=>  100 rank < g n  (rank an integer).
    let committed_under = |g: u8| (rank as u32) * 100 < (g as u32) * (n as u32);
    g_percents
        .iter()
        .position(|&g| committed_under(g))
        .unwrap_or(g_percents.len()) as u8
}

/// `ceil(2^32 / d)` for d = 1..=256 (index 0 unused): `(x * R[d]) >> 32 == x / d` for every
/// x < 2^32 / d, far above the 100 x 256 a percentage needs.
const RECIPROCALS: [u64; 257] = {
    let mut r = [0u64; 257];
    let mut d = 1;
    while d < 257 {
        r[d] = (1u64 << 32).div_ceil(d as u64);
        d += 1;
    }
    r
};

/// `min(100, floor(100 yes / total))`, and 100 for `total == 0`: what
/// [`QuorumEstimate::max_percent`] returns once enough messages are stored, by a multiply.
#[inline]
pub fn percent_floor(yes: u16, total: u16) -> u8 {
    if total == 0 {
        return 100;
    }
    match RECIPROCALS.get(usize::from(total)) {
        Some(&r) => ((u64::from(yes) * 100 * r) >> 32).min(100) as u8,
        None => ((u32::from(yes) * 100) / u32::from(total)).min(100) as u8,
    }
}

/// b_q's `max_percent` for every G-index into `max_percent`, from the buffer's histogram `by_g`
/// by G-index of the counted entries: what [`QuorumEstimate::max_percent`] gives for each G.
#[inline]
fn percents(
    by_g: &[u8; MAX_G + 1],
    stored: u8,
    counted: u8,
    own_g_index: u8,
    rule: QuorumRule,
    max_percent: &mut [Option<u8>],
) {
    if stored < rule.min_messages {
        max_percent.fill(None);
        return;
    }
    let own = usize::from(own_g_index);
    let mut committed = 0u8;
    for (j, (out, &here)) in max_percent.iter_mut().zip(by_g.iter()).enumerate() {
        committed += here;
        // QuorumEstimate::max_percent's votes, without its division.
        let (yes, total) = if rule.count_own_state {
            (
                u16::from(committed) + u16::from(own <= j),
                u16::from(counted) + 1,
            )
        } else {
            (u16::from(committed), u16::from(counted))
        };
        *out = Some(percent_floor(yes, total));
    }
}

/// The configuration whose buffer a configuration's buffer equals: AN_t^k maps to AN_t.
pub fn family_of(config: &ProtocolConfig) -> ProtocolConfig {
    match config.protocol {
        Protocol::AnTk { mean, .. } => ProtocolConfig {
            protocol: Protocol::AnT { mean },
            time_base: config.time_base,
        },
        _ => *config,
    }
}

/// Families of a list of configurations: (distinct family configs, family index per config).
pub fn families(configs: &[ProtocolConfig]) -> (Vec<ProtocolConfig>, Vec<u8>) {
    let mut fams: Vec<ProtocolConfig> = Vec::new();
    let mut index = Vec::with_capacity(configs.len());
    for c in configs {
        let f = family_of(c);
        let i = match fams.iter().position(|x| *x == f) {
            Some(i) => i,
            None => {
                fams.push(f);
                fams.len() - 1
            }
        };
        index.push(i as u8);
    }
    (fams, index)
}

/// One sensor, whether the bank has seen its buffer, and its senders (if counted).
#[derive(Clone, Debug)]
struct Family<const CAP: usize> {
    sensor: QuorumSensor<u16, SenderTag, CAP>,
    rng: RobotRng,
    /// A message arrived since [`Bank::observe_changed`] last looked (true at first). Nothing
    /// else changes what an observation reads: the passing of time only moves the expired
    /// count and the clock, never the entries or their order.
    changed: bool,
    /// The buffer's senders, kept at each reception; `None` for swarms of more than
    /// [`COUNTED_SWARM_MAX`] robots, whose observations walk the buffer instead.
    senders: Option<SenderCounts>,
}

/// Largest swarm whose banks keep each family's senders counted (`SenderCounts`): that
/// takes 2 N bytes a family, 3 KB a robot for the paper's six families at N = 256 (768 KB for
/// the swarm), and would take 1.2 GB at N = 10,000. Larger swarms' observations walk the
/// buffers, which is O(B_M) whatever N is.
pub const COUNTED_SWARM_MAX: usize = 256;

/// A family's stored entries by G-index and by sender, kept by qs-core's [`Tally`] as each
/// reception stores and evicts.
///
/// Why: an observation then reads a view from these and the view's few masked entries
/// instead of walking the whole buffer (99 entries in hd100, about 14 instructions each).
/// Every entry of a family's buffer counts (a family's mask is [`Mask::None`]); a view masking
/// its m lowest takes those m out (see [`read_views_counted`]). Tags of no robot are not
/// counted, as the walk leaves them out.
#[derive(Clone, Debug)]
struct SenderCounts {
    /// Stored entries by G-index.
    by_g: [u8; MAX_G + 1],
    /// Senders with at least one stored entry.
    distinct: u8,
    /// Indexed by sender: its G-index (clamped to [`MAX_G`]) and its stored entries (at most
    /// B_M <= 255), side by side so that one bounds test and one line give both.
    per_sender: Box<[[u8; 2]]>,
}

impl SenderCounts {
    fn new(g_index_of: &[u8]) -> Self {
        SenderCounts {
            by_g: [0; MAX_G + 1],
            distinct: 0,
            per_sender: g_index_of
                .iter()
                .map(|&g| [g.min(MAX_G as u8), 0])
                .collect(),
        }
    }

    /// One more stored entry from `tag`; nothing for a tag of no robot.
    #[inline(always)]
    fn add(&mut self, tag: SenderTag) {
        if let Some([g, n]) = self.per_sender.get_mut(usize::from(tag)) {
            let g = usize::from(*g) & MAX_G;
            self.by_g[g] = self.by_g[g].wrapping_add(1);
            self.distinct = self.distinct.wrapping_add(u8::from(*n == 0));
            *n = n.wrapping_add(1);
        }
    }

    /// One stored entry less from `tag`; nothing for a tag of no robot.
    #[inline(always)]
    fn remove(&mut self, tag: SenderTag) {
        take_out(
            &mut self.per_sender,
            tag,
            &mut self.by_g,
            &mut self.distinct,
        );
    }
}

/// One entry from `tag` out of `by_g` and `distinct` and out of its sender's count in
/// `per_sender` ([`SenderCounts`]' layout); nothing for a tag of no robot.
#[inline(always)]
fn take_out(
    per_sender: &mut [[u8; 2]],
    tag: SenderTag,
    by_g: &mut [u8; MAX_G + 1],
    distinct: &mut u8,
) {
    if let Some([g, n]) = per_sender.get_mut(usize::from(tag)) {
        let g = usize::from(*g) & MAX_G;
        by_g[g] = by_g[g].wrapping_sub(1);
        *n = n.wrapping_sub(1);
        *distinct = distinct.wrapping_sub(u8::from(*n == 0));
    }
}

/// The sensor's [`Tally`]: every entry of a family's buffer counts.
impl Tally<u16, SenderTag> for SenderCounts {
    #[inline]
    fn count(&mut self, e: &Entry<u16, SenderTag>) {
        self.add(e.tag);
    }

    #[inline]
    fn uncount(&mut self, e: &Entry<u16, SenderTag>) {
        self.remove(e.tag);
    }
}

/// Every protocol configuration of one robot, fed the same messages.
#[derive(Clone, Debug)]
pub struct Bank<const CAP: usize> {
    families: Vec<Family<CAP>>,
    /// Per configuration: (family index, mask).
    views: Vec<(u8, Mask)>,
    /// Per family: its views as (mask, configuration), in configuration order.
    family_views: Vec<Vec<(Mask, u16)>>,
    /// Per configuration: distinct senders among the counted entries at its last observation.
    distinct_seen: Vec<u8>,
    /// Per configuration: what its last reading was computed from ([`ViewKey::NONE`] before
    /// the first). A family that took a message often leaves some views reading the same
    /// (the new entry replaced one of the same G-index, or fell under the mask): those are
    /// not computed nor handed on again.
    last_read: Vec<ViewKey>,
    /// Scratch of the observations: one family's (masked count, configuration).
    by_masked: Vec<(u8, u16)>,
    /// G-index of every robot (sender), one table per run shared by every bank.
    g_index_of: Arc<[u8]>,
    /// This robot's own G-index.
    own_g_index: u8,
    /// Receptions not yet handed to the sensors (see [`Bank::settle`]).
    pending: PendingReceptions,
}

/// Most receptions a bank holds back before handing them on: a second's worth at ARGoS's
/// limit of 3 robot frames per step and 10 steps a second is 30.
const PENDING_CAP: usize = 32;

/// The receptions a bank has taken since its sensors last saw any, in arrival order.
///
/// Why: a bank's six sensors are read once a simulated second, but written at every reception
/// (6.5 a robot-second), and between two receptions of one robot the other robots' banks and
/// the world go through the cache. Handing a second's receptions on together, family by family,
/// just before that family's buffer is read, brings each buffer into the cache once a second
/// instead of once a reception. Each sensor sees the same calls in the same order with the same
/// clock values and its own stream, so its bits are those of receiving at once.
#[derive(Clone, Debug)]
struct PendingReceptions {
    /// (kilo-tick, sender, on-air commitment) of each reception, oldest first.
    list: [(u32, SenderTag, bool); PENDING_CAP],
    len: u8,
}

impl Default for PendingReceptions {
    fn default() -> Self {
        PendingReceptions {
            list: [(0, 0, false); PENDING_CAP],
            len: 0,
        }
    }
}

impl PendingReceptions {
    fn as_slice(&self) -> &[(u32, SenderTag, bool)] {
        &self.list[..usize::from(self.len)]
    }
}

impl<const CAP: usize> Family<CAP> {
    /// Hands `pending` to this family's sensor, in order, counting its senders if it keeps
    /// them.
    #[inline]
    fn take(&mut self, pending: &[(u32, SenderTag, bool)]) {
        match &mut self.senders {
            Some(senders) => {
                for &(now, sender, committed) in pending {
                    self.sensor
                        .receive(committed, sender, now, &mut self.rng, senders);
                }
            }
            None => {
                for &(now, sender, committed) in pending {
                    self.sensor
                        .receive(committed, sender, now, &mut self.rng, &mut ());
                }
            }
        }
        self.changed |= !pending.is_empty();
    }
}

/// Everything a view's reading ([`percents`]) is computed from besides the robot's own
/// G-index (fixed): the counted entries' histogram by G-index, the stored and counted numbers
/// and the rule. Equal keys give equal readings. The histogram comes first and 16-byte
/// aligned, so that comparing a key just built loads what its two 16-byte stores wrote (a load
/// straddling several stores waits for them all; perf showed such a load as 8 % of
/// `observe_changed`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(16))]
struct ViewKey {
    by_g: [u8; MAX_G + 1],
    stored: u8,
    counted: u8,
    min_messages: u8,
    count_own_state: bool,
}

impl ViewKey {
    /// The key of no buffer (more counted than stored): before a view's first reading.
    const NONE: ViewKey = ViewKey {
        by_g: [0; MAX_G + 1],
        stored: 0,
        counted: 1,
        min_messages: 0,
        count_own_state: false,
    };
}

/// Entries counted by G-index (masked to [`MAX_G`]). On x86-64 the 32 counts live in two SSE2
/// registers and an entry adds one with a compare and a subtract; a byte array on the stack
/// would chain every two entries of the same G through a store and a load (perf showed that
/// chain as a quarter of `observe_changed`).
#[derive(Clone, Copy)]
struct GCounts {
    #[cfg(target_arch = "x86_64")]
    lanes: [core::arch::x86_64::__m128i; 2],
    #[cfg(not(target_arch = "x86_64"))]
    counts: [u8; MAX_G + 1],
}

// Two registers of 16 byte lanes hold every G-index.
const _: () = assert!(MAX_G + 1 == 32);

/// Row g: 1 in byte g, 0 elsewhere ([`GCounts::add_row`]'s increments).
#[cfg(target_arch = "x86_64")]
#[repr(C, align(16))]
struct OneHot([[u8; MAX_G + 1]; MAX_G + 1]);

#[cfg(target_arch = "x86_64")]
static ONE_HOT: OneHot = {
    let mut rows = [[0u8; MAX_G + 1]; MAX_G + 1];
    let mut g = 0;
    while g <= MAX_G {
        rows[g][g] = 1;
        g += 1;
    }
    OneHot(rows)
};

impl Default for GCounts {
    fn default() -> GCounts {
        GCounts {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: SSE2, part of x86-64; registers only.
            lanes: unsafe { [core::arch::x86_64::_mm_setzero_si128(); 2] },
            #[cfg(not(target_arch = "x86_64"))]
            counts: [0; MAX_G + 1],
        }
    }
}

impl GCounts {
    /// One more entry of G-index `g & MAX_G` (wrapping at 256, as `u8` addition does in a
    /// release build; a buffer holds far fewer entries).
    #[cfg(test)]
    fn add(&mut self, g: u8) {
        self.add_row(u32::from(g & MAX_G as u8) * ROW_BYTES);
    }

    /// One more entry of the G-index whose row starts `row` bytes into the table ([`SenderMarks`]'
    /// low bits: G-index x 32; bits outside `MAX_G` x 32 are ignored).
    #[inline(always)]
    fn add_row(&mut self, row: u32) {
        let row = (row & (MAX_G as u32 * ROW_BYTES)) as usize;
        #[cfg(target_arch = "x86_64")]
        // SAFETY: SSE2, part of x86-64; `row` is a multiple of 32 below 32 x 32, so the two
        // loads read one 32-byte row of `ONE_HOT` (1 KB, aligned to 16).
        unsafe {
            use core::arch::x86_64::*;
            // G's one-hot row added: two loads from a 1 KB table that stays in cache, where
            // broadcasting g and comparing it with every lane took eight instructions.
            let at = ONE_HOT.0.as_ptr().cast::<u8>().add(row).cast::<__m128i>();
            self.lanes[0] = _mm_add_epi8(self.lanes[0], _mm_load_si128(at));
            self.lanes[1] = _mm_add_epi8(self.lanes[1], _mm_load_si128(at.add(1)));
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let g = row / ROW_BYTES as usize;
            self.counts[g] = self.counts[g].wrapping_add(1);
        }
    }

    /// The counts, index G.
    #[inline(always)]
    fn get(&self) -> [u8; MAX_G + 1] {
        #[cfg(target_arch = "x86_64")]
        {
            let mut out = [0u8; MAX_G + 1];
            for (half, lane) in out.chunks_exact_mut(16).zip(&self.lanes) {
                // SAFETY: `half` holds the 16 bytes written; SSE2 is part of x86-64.
                unsafe { core::arch::x86_64::_mm_storeu_si128(half.as_mut_ptr().cast(), *lane) };
            }
            out
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.counts
    }
}

/// What a robot's views are read with: its own G-index, the quorum rule, and the scratch
/// each reading is written to (`max_percent`, one per G).
struct Reading<'a> {
    own_g_index: u8,
    rule: QuorumRule,
    max_percent: &'a mut [Option<u8>],
}

impl Reading<'_> {
    /// Reads configuration `c`'s view from its counted entries' histogram `by_g` (`counted` of
    /// `stored`, `distinct` senders): calls `view(c, reading, stored, distinct)`, where
    /// `reading` is `max_percent` written for every G, or None when `is_new(c, key)` says the
    /// view's [`ViewKey`] gives the reading it had (nothing computed).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn hand(
        &mut self,
        c: usize,
        by_g: [u8; MAX_G + 1],
        stored: u8,
        counted: u8,
        distinct: u8,
        is_new: &mut impl FnMut(usize, &ViewKey) -> bool,
        view: &mut impl FnMut(usize, Option<&[Option<u8>]>, u8, u8),
    ) {
        let key = ViewKey {
            by_g,
            stored,
            counted,
            min_messages: self.rule.min_messages,
            count_own_state: self.rule.count_own_state,
        };
        if is_new(c, &key) {
            let max_percent = &mut *self.max_percent;
            percents(
                &by_g,
                stored,
                counted,
                self.own_g_index,
                self.rule,
                max_percent,
            );
            view(c, Some(max_percent), stored, distinct);
        } else {
            view(c, None, stored, distinct);
        }
    }
}

/// Reads one family's buffer for each of its views, given as (masked count, configuration)
/// in ascending masked count: walks `entries` once from the highest down, keeping the counted
/// entries' histogram by G-index and their distinct senders (`marks`), and at each view's
/// masked count reads the view ([`Reading::hand`]).
/// Tags of no robot count in `stored` and `counted` only.
#[inline]
fn read_views(
    entries: &[Entry<u16, SenderTag>],
    by_masked: &[(u8, u16)],
    marks: &mut SenderMarks,
    reading: &mut Reading,
    mut is_new: impl FnMut(usize, &ViewKey) -> bool,
    mut view: impl FnMut(usize, Option<&[Option<u8>]>, u8, u8),
) {
    let stored = entries.len() as u8;
    let mut by_g = GCounts::default();
    let mut distinct = 0u8;
    let stamped = marks.next_walk() << 16;
    // entries[next..] are in `by_g` and `distinct`.
    let mut next = entries.len();
    for &(masked, c) in by_masked.iter().rev() {
        let m = usize::from(masked).min(next);
        let mut visit = |tag: SenderTag| {
            if let Some(w) = marks.words.get_mut(usize::from(tag)) {
                let row = *w & (MAX_G as u32 * ROW_BYTES);
                by_g.add_row(row);
                distinct += u8::from(*w < stamped);
                *w = stamped | row;
            }
        };
        // Two entries a turn (highest first, as one at a time): half the loop's own counting
        // and branching per entry (callgrind: about 14 instructions an entry, from 17).
        let mut pairs = entries[m..next].rchunks_exact(2);
        for pair in &mut pairs {
            visit(pair[1].tag);
            visit(pair[0].tag);
        }
        if let [e] = pairs.remainder() {
            visit(e.tag);
        }
        next = m;
        let counted = stored - m as u8;
        reading.hand(
            usize::from(c),
            by_g.get(),
            stored,
            counted,
            distinct,
            &mut is_new,
            &mut view,
        );
    }
}

/// [`read_views`] from a family's [`SenderCounts`] instead of a walk: the views in ascending
/// masked count, each the counts with the entries below its masked count taken out (their
/// senders' counts lowered in place, and raised again at the end). The same keys, readings,
/// stored and distinct counts as the walk, for each view (`view` is called in ascending masked
/// count, the walk's reverse; each call concerns its own configuration).
#[inline]
fn read_views_counted(
    entries: &[Entry<u16, SenderTag>],
    by_masked: &[(u8, u16)],
    senders: &mut SenderCounts,
    reading: &mut Reading,
    mut is_new: impl FnMut(usize, &ViewKey) -> bool,
    mut view: impl FnMut(usize, Option<&[Option<u8>]>, u8, u8),
) {
    let stored = entries.len() as u8;
    let mut by_g = senders.by_g;
    let mut distinct = senders.distinct;
    // entries[..next] are out of `by_g`, `distinct` and their senders' counts until the end.
    let mut next = 0;
    for &(masked, c) in by_masked {
        let m = usize::from(masked).min(entries.len()).max(next);
        for e in &entries[next..m] {
            take_out(&mut senders.per_sender, e.tag, &mut by_g, &mut distinct);
        }
        next = m;
        let counted = stored - m as u8;
        reading.hand(
            usize::from(c),
            by_g,
            stored,
            counted,
            distinct,
            &mut is_new,
            &mut view,
        );
    }
    for e in &entries[..next] {
        if let Some([_, n]) = senders.per_sender.get_mut(usize::from(e.tag)) {
            *n = n.wrapping_add(1);
        }
    }
}

impl<const CAP: usize> Bank<CAP> {
    /// A bank for one robot. `configs` must already be validated for `CAP`; `rng_for(f)` gives
    /// the timeout stream of family `f` (see [`families`]).
    pub fn new(
        configs: &[ProtocolConfig],
        mut rng_for: impl FnMut(usize) -> RobotRng,
        g_index_of: &Arc<[u8]>,
        own: usize,
        now: u32,
    ) -> Result<Self, qs_core::ConfigError> {
        let (fams, index) = families(configs);
        for c in configs {
            // The views' masks must be valid for this capacity, as the sensors would check.
            c.validate(CAP.min(255) as u8, 15)?;
        }
        let families = fams
            .iter()
            .enumerate()
            .map(|(f, &c)| {
                Ok(Family {
                    sensor: QuorumSensor::new(c, now)?,
                    rng: rng_for(f),
                    changed: true,
                    senders: (g_index_of.len() <= COUNTED_SWARM_MAX)
                        .then(|| SenderCounts::new(g_index_of)),
                })
            })
            .collect::<Result<Vec<_>, qs_core::ConfigError>>()?;
        let mut family_views = vec![Vec::new(); families.len()];
        for (c, (config, &f)) in configs.iter().zip(&index).enumerate() {
            family_views[usize::from(f)].push((config.mask(), c as u16));
        }
        Ok(Bank {
            families,
            family_views,
            views: configs
                .iter()
                .zip(&index)
                .map(|(c, &f)| (f, c.mask()))
                .collect(),
            distinct_seen: vec![0; configs.len()],
            last_read: vec![ViewKey::NONE; configs.len()],
            by_masked: Vec::with_capacity(configs.len()),
            g_index_of: Arc::clone(g_index_of),
            own_g_index: g_index_of.get(own).copied().unwrap_or(MAX_G as u8),
            pending: PendingReceptions::default(),
        })
    }

    /// Hands every held-back reception to the sensors. The readers that take `&self`
    /// ([`Bank::buffer_of`], [`Bank::estimate_under`], [`Bank::estimate_of`], the LED's
    /// [`QuorumSink::estimate`]) see the sensors as of the last settle; the observations settle
    /// themselves.
    pub fn settle(&mut self) {
        for fam in &mut self.families {
            fam.take(self.pending.as_slice());
        }
        self.pending.len = 0;
    }

    /// Receptions held back since the last settle.
    pub fn unsettled(&self) -> usize {
        usize::from(self.pending.len)
    }

    /// Number of configurations (views).
    pub fn configs(&self) -> usize {
        self.views.len()
    }

    /// Number of sensors actually run.
    pub fn sensors(&self) -> usize {
        self.families.len()
    }

    /// Observes configuration `c` for every G: writes b_q's `max_percent` for each G-index into
    /// `max_percent`, and returns (stored, distinct senders among the counted entries). For
    /// tests and inspection (it allocates); the simulator calls [`Bank::observe_changed`].
    pub fn observe(
        &mut self,
        c: usize,
        rule: QuorumRule,
        max_percent: &mut [Option<u8>],
    ) -> (u8, u8) {
        self.settle();
        let Some(&(f, mask)) = self.views.get(c) else {
            max_percent.fill(None);
            return (0, 0);
        };
        let entries = self.families[usize::from(f)].sensor.buffer().entries();
        let masked = mask.masked(entries.len() as u8, CAP as u8);
        let mut marks = SenderMarks::new(&self.g_index_of);
        let mut out = (entries.len() as u8, 0);
        let mut reading = Reading {
            own_g_index: self.own_g_index,
            rule,
            max_percent,
        };
        read_views(
            entries,
            &[(masked, c as u16)],
            &mut marks,
            &mut reading,
            |_, _| true,
            |_, _, stored, distinct| out = (stored, distinct),
        );
        out
    }

    /// Settles (see [`Bank::settle`]), then observes every configuration whose family received a
    /// message since the last call (all of them at the first call) and hands each whose
    /// reading's inputs (its `ViewKey`) changed to `on_change(config, max_percent, stored)`; adds
    /// every configuration's distinct senders, changed or not, to `diversity[config]`. A
    /// configuration left out reads exactly as at its last observation. `marks` is the run's
    /// scratch of senders ([`SenderMarks::new`] of the G-indices this bank was built with).
    pub fn observe_changed(
        &mut self,
        rule: QuorumRule,
        max_percent: &mut [Option<u8>],
        diversity: &mut [u64],
        marks: &mut SenderMarks,
        mut on_change: impl FnMut(usize, &[Option<u8>], u8),
    ) {
        let Bank {
            families,
            family_views,
            distinct_seen,
            last_read,
            by_masked,
            own_g_index,
            pending,
            ..
        } = self;
        let mut reading = Reading {
            own_g_index: *own_g_index,
            rule,
            max_percent,
        };
        for (fam, views) in families.iter_mut().zip(family_views.iter()) {
            // The second's receptions, just before the buffer they went into is read.
            fam.take(pending.as_slice());
            if !fam.changed {
                continue;
            }
            fam.changed = false;
            let entries = fam.sensor.buffer().entries();
            let stored = entries.len() as u8;
            by_masked.clear();
            by_masked.extend(
                views
                    .iter()
                    .map(|&(mask, c)| (mask.masked(stored, CAP as u8), c)),
            );
            by_masked.sort_unstable();
            let is_new = |c: usize, key: &ViewKey| {
                let new = last_read[c] != *key;
                last_read[c] = *key;
                new
            };
            let view = |c: usize, reading: Option<&[Option<u8>]>, stored: u8, distinct: u8| {
                distinct_seen[c] = distinct;
                if let Some(mp) = reading {
                    on_change(c, mp, stored);
                }
            };
            match &mut fam.senders {
                Some(senders) => {
                    read_views_counted(entries, by_masked, senders, &mut reading, is_new, view)
                }
                None => read_views(entries, by_masked, marks, &mut reading, is_new, view),
            }
        }
        pending.len = 0;
        for (d, &seen) in diversity.iter_mut().zip(distinct_seen.iter()) {
            *d += u64::from(seen);
        }
    }

    /// This robot's G-index (see [`g_index_of_rank`]).
    pub fn own_g_index(&self) -> u8 {
        self.own_g_index
    }

    /// Configuration `c`'s buffer, lowest remaining timeout first, and how many of its lowest
    /// entries the view masks; empty for an unknown `c`.
    pub fn buffer_of(&self, c: usize) -> (&[Entry<u16, SenderTag>], u8) {
        let Some(&(f, mask)) = self.views.get(c) else {
            return (&[], 0);
        };
        let entries = self.families[f as usize].sensor.buffer().entries();
        (entries, mask.masked(entries.len() as u8, CAP as u8))
    }

    /// Configuration `c`'s estimate with the senders committed under G-index `g_index`: what
    /// [`Bank::observe`]'s `max_percent[g_index]` is computed from, without touching the bank.
    pub fn estimate_under(&self, c: usize, g_index: usize) -> QuorumEstimate {
        let (entries, masked) = self.buffer_of(c);
        let counted = entries.get(masked as usize..).unwrap_or(&[]);
        let committed = counted
            .iter()
            .filter(|e| {
                self.g_index_of
                    .get(e.tag as usize)
                    .is_some_and(|&g| (g as usize) <= g_index)
            })
            .count();
        QuorumEstimate {
            stored: entries.len() as u8,
            counted: counted.len() as u8,
            committed: committed as u8,
        }
    }

    /// The estimate of configuration `c` under the on-air commitment bits.
    pub fn estimate_of(&self, c: usize) -> QuorumEstimate {
        let Some(&(f, mask)) = self.views.get(c) else {
            return QuorumEstimate::default();
        };
        let sensor = &self.families[f as usize].sensor;
        let est = sensor.estimate();
        let entries = sensor.buffer().entries();
        let masked = mask.masked(est.stored, CAP as u8);
        let lowest = entries.get(..masked as usize).unwrap_or(&[]);
        let hidden = lowest.iter().filter(|e| e.committed()).count() as u8;
        QuorumEstimate {
            stored: est.stored,
            counted: est.stored - masked,
            committed: est.committed - hidden,
        }
    }
}

/// The behaviour's sink: every message into every family (held back until the next
/// observation or settle); the LED shows configuration 0.
impl<const CAP: usize> QuorumSink<SenderTag> for Bank<CAP> {
    #[inline]
    fn receive(&mut self, committed: bool, sender: SenderTag, now: u32) {
        if usize::from(self.pending.len) == PENDING_CAP {
            self.settle();
        }
        self.pending.list[usize::from(self.pending.len)] = (now, sender, committed);
        self.pending.len += 1;
    }
    /// Nothing, on purpose: each sensor brings its clock to `now` itself when it receives
    /// (`QuorumSensor::receive` advances first, and advancing in one step or many gives the same
    /// buffer), and nothing the bank reads between receptions (entries, their order, their
    /// tags) depends on the clock: time only moves the expired count. Advancing every family on
    /// every kilo-tick touched each robot's sensors 31 times a second for nothing.
    #[inline]
    fn advance_to(&mut self, _now: u32) {}
    /// As of the last [`Bank::settle`] (the simulator settles before an observer reads).
    fn estimate(&self) -> QuorumEstimate {
        self.estimate_of(0)
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    use super::*;
    use qs_core::{TimeBase, TimeoutMean};

    /// The tests' time base: 15-bit timeouts in kilo-ticks.
    const BASE: TimeBase = TimeBase { bits: 15, shift: 0 };

    fn an() -> ProtocolConfig {
        ProtocolConfig {
            protocol: Protocol::An,
            time_base: BASE,
        }
    }

    fn an_t(mean: TimeoutMean) -> ProtocolConfig {
        ProtocolConfig {
            protocol: Protocol::AnT { mean },
            time_base: BASE,
        }
    }

    /// The G-index of each of `n` senders under the paper's 13 G, sender r holding rank
    /// (r x `stride`) mod n (`stride` coprime to n: every rank once).
    fn paper_g_indices(n: u16, stride: u16) -> Vec<u8> {
        let gs: Vec<u8> = (0..13).map(|j| 52 + 4 * j).collect();
        (0..n)
            .map(|r| g_index_of_rank((r * stride) % n, n, &gs))
            .collect()
    }

    fn an_tk(mean: TimeoutMean, k: u8, mask_when_above_k: bool) -> ProtocolConfig {
        ProtocolConfig {
            protocol: Protocol::AnTk {
                mean,
                k,
                mask_when_above_k,
            },
            time_base: BASE,
        }
    }

    /// The registers count what a byte array counts: every G-index, values above
    /// [`MAX_G`] masked, more than 255 entries of one G wrapping.
    #[test]
    fn g_counts_count_as_an_array() {
        let mut r: u32 = 0x2468_ACE1;
        for len in [0, 1, 5, 31, 32, 300, 700] {
            let mut counts = GCounts::default();
            let mut want = [0u8; MAX_G + 1];
            for k in 0..len {
                r ^= r << 13;
                r ^= r >> 17;
                r ^= r << 5;
                // Long runs of one G (the wrap), then anything up to 255 (the mask).
                let g = if len == 700 && k < 400 { 7 } else { r as u8 };
                counts.add(g);
                want[usize::from(g) & MAX_G] = want[usize::from(g) & MAX_G].wrapping_add(1);
            }
            assert_eq!(counts.get(), want, "{len} entries");
        }
    }

    #[test]
    fn g_index_matches_ceil_rule() {
        let gs: Vec<u8> = (0..13).map(|j| 52 + 4 * j).collect();
        for n in [25u16, 100] {
            for j in 0..13 {
                let committed = (0..n)
                    .filter(|&r| (g_index_of_rank(r, n, &gs) as usize) <= j)
                    .count();
                let expect = (gs[j] as u32 * n as u32).div_ceil(100);
                assert_eq!(committed as u32, expect, "n {n} G {}", gs[j]);
            }
        }
    }

    /// `observe_changed` (each changed family read once, from its sender counts or by a walk,
    /// unchanged ones skipped) reads what `observe` (a walk) of every configuration reads,
    /// every second, seconds without messages included, tags of no robot included.
    #[test]
    fn observe_changed_equals_observing_everything() {
        // 25 robots: the counts; one robot more than the counts are kept for: the walk.
        for n in [25, COUNTED_SWARM_MAX as u16 + 1] {
            observe_changed_equals_observing_everything_of(n);
        }
    }

    fn observe_changed_equals_observing_everything_of(n: u16) {
        let m60 = TimeoutMean::from_seconds(60, BASE).unwrap();
        let m300 = TimeoutMean::from_seconds(300, BASE).unwrap();
        let configs = [
            an_tk(m60, 10, false),
            an(),
            an_tk(m60, 1, false),
            an_t(m60),
            an_tk(m300, 5, true),
            an_tk(m300, 2, false),
        ];
        let g_of = paper_g_indices(n, 11);
        for rule in [
            QuorumRule::PAPER,
            QuorumRule {
                min_messages: 3,
                count_own_state: true,
            },
        ] {
            let seed = |f: usize| RobotRng::seed_from_u64(7 + f as u64);
            let mut fast = Bank::<24>::new(&configs, seed, &g_of.clone().into(), 4, 0).unwrap();
            let counted = usize::from(n) <= COUNTED_SWARM_MAX;
            assert!(fast.families.iter().all(|f| f.senders.is_some() == counted));
            let mut every = fast.clone();
            let mut marks = SenderMarks::new(&g_of);
            let mut seen = vec![[None; 13]; configs.len()];
            let mut s = 5u64;
            let mut now = 0u32;
            let mut changes = 0;
            for _second in 0..3000 {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                // 0..3 messages a second, so some seconds have none.
                for _ in 0..(s >> 62) {
                    s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                    // Senders 0..25, and now and then a tag of no robot (n and above).
                    let sender = ((s >> 33) % 28) as u16;
                    let sender = if sender < 25 { sender } else { n + sender };
                    let on_air = g_of.get(usize::from(sender)) == Some(&0);
                    fast.receive(on_air, sender, now);
                    every.receive(on_air, sender, now);
                }
                // `buffer_of` below reads what the sensors were handed.
                every.settle();
                now += 31;
                let (mut d_fast, mut d_every) = (vec![0u64; 6], vec![0u64; 6]);
                let mut mp = [None; 13];
                fast.observe_changed(rule, &mut mp, &mut d_fast, &mut marks, |c, m, stored| {
                    seen[c].copy_from_slice(m);
                    assert_eq!(stored, every.buffer_of(c).0.len() as u8);
                    changes += 1;
                });
                for c in 0..configs.len() {
                    let (_, distinct) = every.observe(c, rule, &mut mp);
                    d_every[c] += u64::from(distinct);
                    assert_eq!(seen[c], mp, "config {c}");
                }
                assert_eq!(d_fast, d_every);
            }
            assert!(
                changes > 1000 && changes < 3000 * configs.len(),
                "{changes}"
            );
        }
    }

    /// A bank that holds its receptions back reads, second by second, what a bank settled at
    /// every reception reads: the same changed views with the same readings, the same
    /// diversity, the same buffers and estimates; seconds with more receptions than it holds
    /// back included (it hands them on early).
    #[test]
    fn held_back_receptions_read_as_received_at_once() {
        let m60 = TimeoutMean::from_seconds(60, BASE).unwrap();
        let configs = [an(), an_t(m60), an_tk(m60, 3, true)];
        let n = 40u16;
        let g_of = paper_g_indices(n, 13);
        let seed = |f: usize| RobotRng::seed_from_u64(31 + f as u64);
        let mut held = Bank::<24>::new(&configs, seed, &g_of.clone().into(), 2, 0).unwrap();
        let mut at_once = held.clone();
        let (mut marks_held, mut marks_at_once) =
            (SenderMarks::new(&g_of), SenderMarks::new(&g_of));
        let mut s = 77u64;
        let mut now = 0u32;
        let mut most_held = 0;
        for _second in 0..2000 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            // Up to 79 receptions a second: more than twice what a bank holds back.
            for _ in 0..((s >> 33) % 80) {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                let sender = ((s >> 33) % u64::from(n)) as u16;
                now += ((s >> 50) % 3) as u32;
                held.receive(g_of[usize::from(sender)] == 0, sender, now);
                at_once.receive(g_of[usize::from(sender)] == 0, sender, now);
                at_once.settle();
                assert!(held.unsettled() <= PENDING_CAP);
                most_held = most_held.max(held.unsettled());
            }
            now += 31;
            let mut mp = [None; 13];
            let (mut d_held, mut d_at_once) = (vec![0u64; 3], vec![0u64; 3]);
            let (mut seen_held, mut seen_at_once) = (Vec::new(), Vec::new());
            held.observe_changed(
                QuorumRule::PAPER,
                &mut mp,
                &mut d_held,
                &mut marks_held,
                |c, m, st| seen_held.push((c, m.to_vec(), st)),
            );
            at_once.observe_changed(
                QuorumRule::PAPER,
                &mut mp,
                &mut d_at_once,
                &mut marks_at_once,
                |c, m, st| seen_at_once.push((c, m.to_vec(), st)),
            );
            assert_eq!(held.unsettled(), 0);
            assert_eq!(seen_held, seen_at_once);
            assert_eq!(d_held, d_at_once);
            for c in 0..configs.len() {
                assert_eq!(held.buffer_of(c), at_once.buffer_of(c), "config {c}");
                assert_eq!(held.estimate_of(c), at_once.estimate_of(c), "config {c}");
            }
        }
        assert_eq!(most_held, PENDING_CAP);
    }

    /// A walk counts each sender once, the next walk forgets the last one's marks, and so
    /// does the walk after the 16-bit stamps run out (the G-indices survive the reset).
    #[test]
    fn sender_marks_forget_between_walks_and_across_the_stamp_limit() {
        let g_of = [0u8, 3, 12, 31];
        let mut marks = SenderMarks::new(&g_of);
        let entries: Vec<Entry<u16, SenderTag>> = {
            let mut sensor = QuorumSensor::<u16, SenderTag, 8>::new(an(), 0).unwrap();
            let mut rng = RobotRng::seed_from_u64(1);
            for sender in [1u16, 2, 1, 3, 1, 9] {
                sensor.receive(false, sender, 0, &mut rng, &mut ());
            }
            sensor.buffer().entries().to_vec()
        };
        let rule = QuorumRule {
            min_messages: 0,
            count_own_state: false,
        };
        let walk = |marks: &mut SenderMarks| {
            let mut mp = [None; 13];
            let mut got = (0, 0);
            let mut reading = Reading {
                own_g_index: 0,
                rule,
                max_percent: &mut mp,
            };
            read_views(
                &entries,
                &[(0, 0)],
                marks,
                &mut reading,
                |_, _| true,
                |_, _, stored, distinct| got = (stored, distinct),
            );
            got
        };
        // Senders 1, 2 and 3 are robots (9 is not): 3 distinct among 6 stored.
        assert_eq!(walk(&mut marks), (6, 3));
        assert_eq!(walk(&mut marks), (6, 3));
        marks.stamp = STAMP_LIMIT - 2;
        for _ in 0..4 {
            assert_eq!(walk(&mut marks), (6, 3));
        }
        assert!(marks.stamp < 4, "the stamps started again");
        let g_kept: Vec<u8> = marks
            .words
            .iter()
            .map(|&w| ((w & 0xffff) / ROW_BYTES) as u8)
            .collect();
        assert_eq!(g_kept, g_of);
    }

    /// The multiply gives qs-core's own `max_percent` for every estimate a buffer can hold,
    /// under both rules and both own states.
    #[test]
    fn percent_floor_equals_max_percent() {
        for counted in 0..=255u8 {
            for committed in 0..=counted {
                for own in [false, true] {
                    for rule in [
                        QuorumRule::PAPER,
                        QuorumRule {
                            min_messages: 0,
                            count_own_state: true,
                        },
                    ] {
                        let e = QuorumEstimate {
                            stored: 255,
                            counted,
                            committed,
                        };
                        let (yes, total) = if rule.count_own_state {
                            (committed as u16 + own as u16, counted as u16 + 1)
                        } else {
                            (committed as u16, counted as u16)
                        };
                        assert_eq!(
                            Some(percent_floor(yes, total)),
                            e.max_percent(rule, own),
                            "{e:?} {rule:?} own {own}"
                        );
                    }
                }
            }
        }
    }

    /// Every view equals a stand-alone qs-core sensor of its own configuration, fed the same
    /// messages with the family's timeout stream.
    #[test]
    fn views_equal_standalone_sensors() {
        let m60 = TimeoutMean::from_seconds(60, BASE).unwrap();
        let m300 = TimeoutMean::from_seconds(300, BASE).unwrap();
        let configs = [
            an(),
            an_t(m60),
            an_tk(m60, 1, false),
            an_tk(m60, 10, false),
            an_tk(m300, 5, false),
            an_tk(m300, 5, true),
        ];
        let (fams, index) = families(&configs);
        assert_eq!(fams.len(), 3);
        let n = 25u16;
        let g_of = paper_g_indices(n, 7);
        let seed = |f: usize| RobotRng::seed_from_u64(1000 + f as u64);
        let mut bank = Bank::<24>::new(&configs, seed, &g_of.clone().into(), 3, 0).unwrap();
        assert_eq!(bank.sensors(), 3);
        let mut alone: Vec<(QuorumSensor<u16, u16, 24>, RobotRng)> = configs
            .iter()
            .zip(&index)
            .map(|(&c, &f)| (QuorumSensor::new(c, 0).unwrap(), seed(f as usize)))
            .collect();
        let mut s = 99u64;
        let mut now = 0u32;
        for _ in 0..4000 {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
            let sender = ((s >> 33) % 25) as u16;
            now += ((s >> 20) % 40) as u32;
            let on_air = g_of[sender as usize] == 0;
            bank.receive(on_air, sender, now);
            for (sensor, rng) in &mut alone {
                sensor.receive(on_air, sender, now, rng, &mut ());
            }
            let mut mp = [None; 13];
            for c in 0..configs.len() {
                let (stored, distinct) = bank.observe(c, QuorumRule::PAPER, &mut mp);
                let sensor = &alone[c].0;
                let counted = sensor.buffer().counted();
                assert_eq!(bank.estimate_of(c), sensor.estimate(), "config {c}");
                assert_eq!(stored, sensor.buffer().len());
                let mut seen = [false; 25];
                counted.iter().for_each(|e| seen[e.tag as usize] = true);
                assert_eq!(
                    distinct as usize,
                    seen.iter().filter(|&&b| b).count(),
                    "config {c}"
                );
                for j in 0..13 {
                    let committed = counted
                        .iter()
                        .filter(|e| g_of[e.tag as usize] as usize <= j)
                        .count() as u8;
                    let e = QuorumEstimate {
                        stored,
                        counted: counted.len() as u8,
                        committed,
                    };
                    assert_eq!(
                        mp[j],
                        e.max_percent(QuorumRule::PAPER, g_of[3] as usize <= j),
                        "config {c} G {j}"
                    );
                    assert_eq!(bank.estimate_under(c, j), e, "config {c} G {j}");
                }
            }
        }
    }
}
