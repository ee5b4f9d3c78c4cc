//! Sample streams: every random number is a pure function of (seed, pixel, sample index,
//! dimension), so any sample range of any pixel can be rendered anywhere and gives the same bits.
//!
//! Two samplers:
//! - `independent`: each number is a hash of the four keys.
//! - `sobol` (default): for each dimension (a 1D or 2D request), the first two dimensions of the
//!   Sobol sequence at the sample index, Owen-scrambled with a seed hashed from (seed, pixel,
//!   dimension) — Burley's hash-based nested uniform scrambling ("Practical Hash-based Owen
//!   Scrambling", JCGT 2020) — at the sample index shuffled per dimension by the same kind of
//!   scramble, which decorrelates the dimensions and keeps every power-of-two block a net. Every prefix of a pixel's samples whose length is a power of two is a
//!   stratified (0,m,2)-net in each 2D request, while each single sample is still uniform and
//!   independent across dimensions (independent scrambles of one point are independent), so the
//!   estimator stays unbiased. The index is never permuted by a function of the total spp, so a render of
//!   `[0, n)` is a prefix of a render of `[0, 2n)`.

pub use tessera_job::SamplerKind;

/// A 64-bit finaliser with full avalanche (splitmix64's).
#[inline]
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A u32's top 24 bits as a float in [0, 1).
#[inline]
fn to_unit(x: u32) -> f32 {
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

/// Laine and Karras's hash-based permutation: each bit is flipped depending on the lower bits
/// only. Applied to bit-reversed values it is an Owen scramble.
#[inline]
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Owen scrambling of a 32-bit fixed-point value in [0, 1).
#[inline]
pub fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

/// First Sobol dimension (van der Corput, base 2) of index `i`, as 32-bit fixed point.
#[inline]
pub fn sobol_dim0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Direction numbers of the second Sobol dimension (primitive polynomial x + 1):
/// `v₀ = 2³¹`, `v_k = v_{k−1} ⊕ (v_{k−1} >> 1)`.
const SOBOL_DIM1_DIRECTIONS: [u32; 32] = {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
};

/// `SOBOL_DIM1_BYTES[k][b]`: the XOR of the direction numbers of the bits set in byte `b` of
/// byte position `k` of the index (the generator matrix applied a byte at a time).
const SOBOL_DIM1_BYTES: [[u32; 256]; 4] = {
    let mut t = [[0u32; 256]; 4];
    let mut k = 0;
    while k < 4 {
        let mut b = 0;
        while b < 256 {
            let mut x = 0;
            let mut bit = 0;
            while bit < 8 {
                if b & (1 << bit) != 0 {
                    x ^= SOBOL_DIM1_DIRECTIONS[k * 8 + bit];
                }
                bit += 1;
            }
            t[k][b] = x;
            b += 1;
        }
        k += 1;
    }
    t
};

/// The XOR of `table[k][byte k of x]` over the four bytes of `x`: a linear map over GF(2)
/// applied a byte at a time.
#[inline]
fn by_bytes(table: &[[u32; 256]; 4], x: u32) -> u32 {
    let b = x.to_le_bytes();
    table[0][b[0] as usize]
        ^ table[1][b[1] as usize]
        ^ table[2][b[2] as usize]
        ^ table[3][b[3] as usize]
}

/// Second Sobol dimension of index `i`, as 32-bit fixed point.
#[inline]
pub fn sobol_dim1(i: u32) -> u32 {
    by_bytes(&SOBOL_DIM1_BYTES, i)
}

/// `owen_scramble(sobol_dim0(i), seed)`, with the two bit reversals that cancel removed.
#[inline]
fn scrambled_dim0(i: u32, seed: u32) -> u32 {
    laine_karras_permutation(i, seed).reverse_bits()
}

/// `SOBOL_DIM1_OF_REVERSED[k][b]`: the table that gives `sobol_dim1(i).reverse_bits()` from the
/// bytes of `j = i.reverse_bits()` (byte `k` of `j` is byte `3 − k` of `i` reversed; reversal is
/// linear over XOR). The 2D request gets its shuffled index in this reversed form first, so the
/// second dimension's lookups need not wait for the reversal the first one needs.
const SOBOL_DIM1_OF_REVERSED: [[u32; 256]; 4] = {
    let mut t = [[0u32; 256]; 4];
    let mut k = 0;
    while k < 4 {
        let mut b = 0;
        while b < 256 {
            t[k][b] = SOBOL_DIM1_BYTES[3 - k][(b as u8).reverse_bits() as usize].reverse_bits();
            b += 1;
        }
        k += 1;
    }
    t
};

/// `sobol_dim1(i).reverse_bits()` from `j = i.reverse_bits()`.
#[inline]
fn sobol_dim1_reversed_of_reversed(j: u32) -> u32 {
    by_bytes(&SOBOL_DIM1_OF_REVERSED, j)
}

/// `(owen_scramble(sobol_dim0(i), seed_x), owen_scramble(sobol_dim1(i), seed_y))` from
/// `j = i.reverse_bits()`, with the two final bit reversals done as one 64-bit reversal.
#[inline]
fn scrambled_dims_01(j: u32, seed_x: u32, seed_y: u32) -> (u32, u32) {
    let x = laine_karras_permutation(j.reverse_bits(), seed_x);
    let y = laine_karras_permutation(sobol_dim1_reversed_of_reversed(j), seed_y);
    // Reversing `y · 2³² + x` puts `x` reversed in the high half, `y` reversed in the low one.
    let both = ((y as u64) << 32 | x as u64).reverse_bits();
    ((both >> 32) as u32, both as u32)
}

/// Dimensions whose hashes [`PixelStreams`] computes once for all of a pixel's samples: the
/// camera's and five vertices' (a path uses five a vertex).
const SHARED_DIMENSIONS: usize = 26;

/// The scrambles of the first dimensions, which all of a pixel's `sobol` samples share: each
/// dimension's hash ([`Sampler::hash_at`]) and, for the lanes of a [`Block`], its index
/// shuffle's, first coordinate's and second coordinate's seeds. Each seed array runs 8 past the
/// last dimension, so that a vector of 8 can be read from any dimension.
#[derive(Clone, Debug)]
struct SharedSeeds {
    hashes: [u64; SHARED_DIMENSIONS],
    shuffle: [u32; SHARED_DIMENSIONS + 8],
    x: [u32; SHARED_DIMENSIONS + 8],
    y: [u32; SHARED_DIMENSIONS + 8],
}

/// The first coordinate's, the index shuffle's and the second coordinate's seeds in a
/// dimension's 64 hashed bits.
#[inline]
fn seeds_of(h: u64) -> (u32, u32, u32) {
    let seed_y = (h.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 32) as u32;
    (h as u32, (h >> 32) as u32, seed_y)
}

/// What the streams of one pixel's samples share: for `sobol`, the seeds of the first
/// dimensions (a dimension's scrambles do not depend on the sample index), computed once for
/// the pixel instead of once a sample. The numbers are those of [`Sampler::new`], bit for bit.
#[derive(Clone, Debug)]
pub struct PixelStreams {
    kind: SamplerKind,
    /// The hash of (seed, pixel) every stream of the pixel starts from.
    base: u64,
    /// `sobol` only: `independent`'s hashes depend on the sample index, and it shares none.
    seeds: Option<SharedSeeds>,
    /// Whether [`Sampler::get_block_at`] may use AVX2.
    avx2: bool,
}

impl PixelStreams {
    pub fn new(kind: SamplerKind, seed: u64, pixel: u64) -> PixelStreams {
        let base = pixel_base(seed, pixel);
        let seeds = (kind == SamplerKind::Sobol).then(|| {
            let first = Sampler::of_pixel(kind, base, 0, None);
            let mut seeds = SharedSeeds {
                hashes: [0; SHARED_DIMENSIONS],
                shuffle: [0; SHARED_DIMENSIONS + 8],
                x: [0; SHARED_DIMENSIONS + 8],
                y: [0; SHARED_DIMENSIONS + 8],
            };
            for d in 0..SHARED_DIMENSIONS {
                seeds.hashes[d] = first.hash_at(d as u32);
                (seeds.x[d], seeds.shuffle[d], seeds.y[d]) = seeds_of(seeds.hashes[d]);
            }
            seeds
        });
        PixelStreams {
            kind,
            base,
            seeds,
            avx2: has_avx2(),
        }
    }

    /// The stream of sample `index` of the pixel.
    #[inline]
    pub fn sampler(&self, index: u32) -> Sampler<'_> {
        let mut s = Sampler::of_pixel(self.kind, self.base, index, self.seeds.as_ref());
        s.avx2 = self.avx2;
        s
    }
}

/// Whether this CPU runs the AVX2 block of numbers.
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The hash of (seed, pixel) that all of a pixel's streams derive from.
#[inline]
fn pixel_base(seed: u64, pixel: u64) -> u64 {
    mix64(mix64(seed ^ 0x9e37_79b9_7f4a_7c15) ^ pixel)
}

/// The stream of one sample of one pixel. Dimensions are consumed in call order; the
/// integrator draws them in a fixed order whatever a path hits.
#[derive(Clone, Debug)]
pub struct Sampler<'a> {
    kind: SamplerKind,
    /// Hash of (seed, pixel) for `sobol`, of (seed, pixel, index) for `independent`: every
    /// dimension's numbers derive from it.
    base: u64,
    /// `index.reverse_bits()` (what `sobol` scrambles), computed once for all dimensions.
    index_reversed: u32,
    dimension: u32,
    /// The hashes of the first dimensions, where a [`PixelStreams`] has them: `seeds`'
    /// hashes, kept as a slice so that [`hash_at`](Self::hash_at) costs one bounds check
    /// (through the `Option` it cost the independent sampler 0.6 % of a Cornell box's
    /// instructions).
    shared: &'a [u64],
    /// The same dimensions' seeds, for blocks.
    seeds: Option<&'a SharedSeeds>,
    /// Whether [`get_block_at`](Self::get_block_at) may use AVX2.
    avx2: bool,
}

impl Sampler<'static> {
    pub fn new(kind: SamplerKind, seed: u64, pixel: u64, index: u32) -> Self {
        let mut s = Sampler::of_pixel(kind, pixel_base(seed, pixel), index, None);
        s.avx2 = has_avx2();
        s
    }
}

impl<'a> Sampler<'a> {
    /// The stream of sample `index` of the pixel whose [`pixel_base`] is `pixel_base`, reading
    /// the seeds of its first dimensions from `shared`.
    #[inline]
    fn of_pixel(
        kind: SamplerKind,
        pixel_base: u64,
        index: u32,
        shared: Option<&'a SharedSeeds>,
    ) -> Self {
        let base = match kind {
            SamplerKind::Independent => {
                mix64(pixel_base ^ (index as u64).wrapping_mul(0xd1b5_4a32_d192_ed03))
            }
            SamplerKind::Sobol => pixel_base,
        };
        Sampler {
            kind,
            base,
            index_reversed: index.reverse_bits(),
            dimension: 0,
            shared: shared.map_or(&[], |s| &s.hashes),
            seeds: shared,
            avx2: false,
        }
    }
}

impl Sampler<'_> {
    /// The next dimension a `get_*` call will use.
    #[inline]
    pub fn dimension(&self) -> u32 {
        self.dimension
    }

    /// Leave `count` dimensions to be read later (or never) with the `*_at` calls: the
    /// dimensions after them are the same whether those are read or not.
    #[inline]
    pub fn reserve(&mut self, count: u32) -> u32 {
        let first = self.dimension;
        self.dimension += count;
        first
    }

    /// 64 hashed bits for the next dimension.
    #[inline]
    fn next_hash(&mut self) -> u64 {
        let d = self.dimension;
        self.dimension += 1;
        self.hash_at(d)
    }

    /// 64 hashed bits for dimension `d`. For `sobol` they do not depend on the sample index
    /// (they are the dimension's scrambles); for `independent` they do.
    #[inline]
    fn hash_at(&self, d: u32) -> u64 {
        if let Some(&h) = self.shared.get(d as usize) {
            return h;
        }
        let d = d as u64;
        match self.kind {
            SamplerKind::Independent => mix64(self.base ^ d),
            SamplerKind::Sobol => mix64(self.base ^ d.wrapping_mul(0xaf25_1af3_b0f0_25b5)),
        }
    }

    /// The sample index shuffled for this dimension by a nested uniform (Owen) scramble of its
    /// bits: each bit flips depending on the higher ones only, so every aligned power-of-two block
    /// of indices maps to a block of the same size, and nets stay nets. It decorrelates the
    /// dimensions, which otherwise would all follow the same point order.
    #[inline]
    fn shuffled_index(&self, seed: u32) -> u32 {
        self.shuffled_index_reversed(seed).reverse_bits()
    }

    /// [`shuffled_index`](Self::shuffled_index) bit-reversed (the scramble's own output).
    #[inline]
    fn shuffled_index_reversed(&self, seed: u32) -> u32 {
        laine_karras_permutation(self.index_reversed, seed)
    }

    /// One number in [0, 1).
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn get_1d(&mut self) -> f32 {
        let h = self.next_hash();
        self.value_1d(h)
    }

    /// The number [`get_1d`](Self::get_1d) gives at dimension `d` (one left by
    /// [`reserve`](Self::reserve)).
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn get_1d_at(&self, d: u32) -> f32 {
        self.value_1d(self.hash_at(d))
    }

    /// The numbers [`get_2d`](Self::get_2d) gives at dimension `d`.
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn get_2d_at(&self, d: u32) -> (f32, f32) {
        self.value_2d(self.hash_at(d))
    }

    #[inline]
    fn value_1d(&self, h: u64) -> f32 {
        match self.kind {
            SamplerKind::Independent => to_unit(h as u32),
            SamplerKind::Sobol => {
                let (seed_x, seed_shuffle, _) = seeds_of(h);
                to_unit(scrambled_dim0(self.shuffled_index(seed_shuffle), seed_x))
            }
        }
    }

    /// Two numbers in [0, 1).
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn get_2d(&mut self) -> (f32, f32) {
        let h = self.next_hash();
        self.value_2d(h)
    }

    #[inline]
    fn value_2d(&self, h: u64) -> (f32, f32) {
        match self.kind {
            SamplerKind::Independent => (to_unit(h as u32), to_unit((h >> 32) as u32)),
            SamplerKind::Sobol => {
                let (seed_x, seed_shuffle, seed_y) = seeds_of(h);
                let j = self.shuffled_index_reversed(seed_shuffle);
                let (x, y) = scrambled_dims_01(j, seed_x, seed_y);
                (to_unit(x), to_unit(y))
            }
        }
    }

    /// Whether [`get_block_at`](Self::get_block_at) computes a block's numbers in fewer
    /// operations than the five single requests (`sobol` where the CPU has AVX2); else it makes
    /// those requests, and a caller that may not need them all is better off making its own.
    #[inline]
    pub fn blocks_pay(&self) -> bool {
        cfg!(target_arch = "x86_64") && self.kind == SamplerKind::Sobol && self.avx2
    }

    /// The numbers of the five dimensions from `first` read as 1D, 2D, 1D, 2D, 1D — what
    /// `get_1d_at(first)`, `get_2d_at(first + 1)`, `get_1d_at(first + 2)`,
    /// `get_2d_at(first + 3)` and `get_1d_at(first + 4)` give, bit for bit — computed together:
    /// for `sobol` the five index shuffles run in the lanes of one AVX2 vector and the seven
    /// coordinates' scrambles in those of another, where the CPU has AVX2.
    #[cfg_attr(not(feature = "profile-split"), inline)]
    #[cfg_attr(feature = "profile-split", inline(never))]
    pub fn get_block_at(&self, first: u32) -> Block {
        #[cfg(target_arch = "x86_64")]
        if self.blocks_pay() {
            let f = first as usize;
            let u = match self.seeds {
                Some(seeds) if f + Block::DIMENSIONS as usize <= SHARED_DIMENSIONS => {
                    let (shuffle, x, y) = (
                        eight(&seeds.shuffle[f..f + 8]),
                        eight(&seeds.x[f..f + 8]),
                        eight(&seeds.y[f..f + 8]),
                    );
                    // SAFETY: `avx2` is set only where the CPU has AVX2.
                    unsafe { block_avx2::scrambled(self.index_reversed, shuffle, x, y) }
                }
                _ => {
                    let (shuffle, x, y) = self.block_seeds(first);
                    // SAFETY: as above.
                    unsafe { block_avx2::scrambled(self.index_reversed, &shuffle, &x, &y) }
                }
            };
            return Block {
                d0: u[0],
                d1: (u[1], u[5]),
                d2: u[2],
                d3: (u[3], u[6]),
                d4: u[4],
            };
        }
        Block {
            d0: self.get_1d_at(first),
            d1: self.get_2d_at(first + 1),
            d2: self.get_1d_at(first + 2),
            d3: self.get_2d_at(first + 3),
            d4: self.get_1d_at(first + 4),
        }
    }

    /// The seeds of the block at `first` (the index shuffles', the first coordinates' and the
    /// second ones') from its dimensions' hashes, where no [`PixelStreams`] holds them.
    #[cfg(target_arch = "x86_64")]
    #[inline(never)]
    fn block_seeds(&self, first: u32) -> ([u32; 8], [u32; 8], [u32; 8]) {
        let (mut shuffle, mut x, mut y) = ([0; 8], [0; 8], [0; 8]);
        for k in 0..Block::DIMENSIONS as usize {
            (x[k], shuffle[k], y[k]) = seeds_of(self.hash_at(first + k as u32));
        }
        (shuffle, x, y)
    }
}

/// The eight seeds a slice starts with, as an array (no copy).
#[cfg(target_arch = "x86_64")]
#[inline]
fn eight(seeds: &[u32]) -> &[u32; 8] {
    seeds[..8].try_into().expect("8 seeds")
}

/// The numbers of a block of five dimensions requested 1D, 2D, 1D, 2D, 1D
/// ([`Sampler::get_block_at`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Block {
    pub d0: f32,
    pub d1: (f32, f32),
    pub d2: f32,
    pub d3: (f32, f32),
    pub d4: f32,
}

impl Block {
    /// The dimensions a block spans.
    pub const DIMENSIONS: u32 = 5;
}

/// `sobol_dim1(i).reverse_bits()` from `i`: Sobol's second generator matrix is Pascal's
/// triangle mod 2, which maps the polynomial whose coefficients are the bits of `i` to the same
/// polynomial of `1 + z`; over GF(2), `(1 + z)^(2^m) = 1 + z^(2^m)`, so the map is five
/// steps, each adding every aligned half-block's high half into its low half. The lanes of
/// [`block_avx2`] compute it so; one at a time the byte tables are cheaper.
#[cfg(test)]
fn sobol_dim1_reversed(mut i: u32) -> u32 {
    i ^= (i >> 1) & 0x5555_5555;
    i ^= (i >> 2) & 0x3333_3333;
    i ^= (i >> 4) & 0x0f0f_0f0f;
    i ^= (i >> 8) & 0x00ff_00ff;
    i ^= i >> 16;
    i
}

/// A [`Block`]'s numbers in the lanes of AVX2 vectors.
#[cfg(target_arch = "x86_64")]
mod block_avx2 {
    use std::arch::x86_64::*;

    /// [`super::laine_karras_permutation`] in each lane.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn laine_karras_permutation(x: __m256i, seed: __m256i) -> __m256i {
        let mut x = _mm256_add_epi32(x, seed);
        for m in [0x6c50_b47cu32, 0xb82f_1e52, 0xc7af_e638, 0x8d22_f6e6] {
            x = _mm256_xor_si256(x, _mm256_mullo_epi32(x, _mm256_set1_epi32(m as i32)));
        }
        x
    }

    /// `u32::reverse_bits` in each lane: the bytes reversed, then each byte's nibbles by
    /// table.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn reverse_bits(x: __m256i) -> __m256i {
        let bytes = _mm256_shuffle_epi8(
            x,
            _mm256_setr_epi8(
                3, 2, 1, 0, 7, 6, 5, 4, 11, 10, 9, 8, 15, 14, 13, 12, 3, 2, 1, 0, 7, 6, 5, 4, 11,
                10, 9, 8, 15, 14, 13, 12,
            ),
        );
        // `REVERSED[n]`: the 4 bits of `n` reversed.
        const REVERSED: [i8; 16] = [0, 8, 4, 12, 2, 10, 6, 14, 1, 9, 5, 13, 3, 11, 7, 15];
        let r = REVERSED;
        let low_table = _mm256_setr_epi8(
            r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11], r[12], r[13],
            r[14], r[15], r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9], r[10], r[11],
            r[12], r[13], r[14], r[15],
        );
        // The same, shifted to the high nibble.
        let high_table = _mm256_slli_epi16::<4>(low_table);
        let nibble = _mm256_set1_epi8(0x0f);
        let low = _mm256_and_si256(bytes, nibble);
        let high = _mm256_and_si256(_mm256_srli_epi16::<4>(bytes), nibble);
        _mm256_or_si256(
            _mm256_shuffle_epi8(high_table, low),
            _mm256_shuffle_epi8(low_table, high),
        )
    }

    /// [`super::sobol_dim1_reversed`] in each lane.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn sobol_dim1_reversed(mut i: __m256i) -> __m256i {
        i = _mm256_xor_si256(
            i,
            _mm256_and_si256(_mm256_srli_epi32::<1>(i), _mm256_set1_epi32(0x5555_5555)),
        );
        i = _mm256_xor_si256(
            i,
            _mm256_and_si256(_mm256_srli_epi32::<2>(i), _mm256_set1_epi32(0x3333_3333)),
        );
        i = _mm256_xor_si256(
            i,
            _mm256_and_si256(_mm256_srli_epi32::<4>(i), _mm256_set1_epi32(0x0f0f_0f0f)),
        );
        i = _mm256_xor_si256(
            i,
            _mm256_and_si256(_mm256_srli_epi32::<8>(i), _mm256_set1_epi32(0x00ff_00ff)),
        );
        _mm256_xor_si256(i, _mm256_srli_epi32::<16>(i))
    }

    /// A block's numbers for the sample whose index reversed is `index_reversed`: lanes 0–4
    /// the five dimensions' first coordinates, 5 and 6 the second coordinates of dimensions 1
    /// and 3 (lane 7 is not used). Lane `k` of `shuffle`, `x` and `y` holds dimension `k`'s
    /// index-shuffle, first-coordinate and second-coordinate seed (lanes 5–7 are not read).
    /// The operations of [`Sampler::value_2d`](super::Sampler) lane by lane.
    ///
    /// The seeds are read straight from where they are kept: copied to the stack first by
    /// scalar stores, their vector loads would wait for the stores to retire.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub unsafe fn scrambled(
        index_reversed: u32,
        shuffle: &[u32; 8],
        x: &[u32; 8],
        y: &[u32; 8],
    ) -> [f32; 8] {
        // SAFETY: 8 u32s read from arrays of 8.
        let (shuffle, x, y) = unsafe {
            (
                _mm256_loadu_si256(shuffle.as_ptr().cast()),
                _mm256_loadu_si256(x.as_ptr().cast()),
                _mm256_loadu_si256(y.as_ptr().cast()),
            )
        };
        // Each lane's scramble seed: the first coordinates', then dimensions 1's and 3's
        // second.
        let second_seeds =
            _mm256_permutevar8x32_epi32(y, _mm256_setr_epi32(0, 0, 0, 0, 0, 1, 3, 0));
        let coordinate = _mm256_blend_epi32::<0b0110_0000>(x, second_seeds);
        // Each dimension's shuffled index, reversed (the permutation's output) and natural.
        let j = laine_karras_permutation(_mm256_set1_epi32(index_reversed as i32), shuffle);
        let i = reverse_bits(j);
        // First coordinates scramble `i` reversed (Sobol's first dimension is the bit
        // reversal, which the final reversal undoes); second ones Sobol's second dimension of
        // `i`, reversed.
        let second = _mm256_permutevar8x32_epi32(
            sobol_dim1_reversed(i),
            _mm256_setr_epi32(0, 0, 0, 0, 0, 1, 3, 0),
        );
        let points = _mm256_blend_epi32::<0b0110_0000>(i, second);
        let scrambled = reverse_bits(laine_karras_permutation(points, coordinate));
        // `to_unit` in each lane: the top 24 bits, exactly a float.
        let u = _mm256_mul_ps(
            _mm256_cvtepi32_ps(_mm256_srli_epi32::<8>(scrambled)),
            _mm256_set1_ps(1.0 / (1u32 << 24) as f32),
        );
        let mut out = [0.0f32; 8];
        // SAFETY: 8 floats into an array of 8.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr(), u) };
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sobol_dim1_tables_match_the_bitwise_definition() {
        for i in [0u32, 1, 2, 3, 255, 256, 0xdead_beef, u32::MAX, 1 << 31] {
            let mut x = 0;
            for (k, v) in SOBOL_DIM1_DIRECTIONS.iter().enumerate() {
                if i & (1 << k) != 0 {
                    x ^= v;
                }
            }
            assert_eq!(sobol_dim1(i), x, "index {i}");
        }
    }

    #[test]
    fn sobol_dim1_by_pascal_steps_matches_the_tables() {
        let hashed = (0..100_000u64).map(|k| mix64(k) as u32);
        for i in [0u32, 1, 2, 3, 255, 256, u32::MAX, 1 << 31]
            .into_iter()
            .chain(hashed)
        {
            assert_eq!(
                sobol_dim1_reversed(i),
                sobol_dim1(i).reverse_bits(),
                "index {i}"
            );
        }
    }

    /// A block's numbers are the single requests' bit for bit: both samplers, with and without
    /// a pixel's shared seeds, blocks inside, across and past the shared dimensions, the AVX2
    /// lanes (where the CPU has them) and the portable code.
    #[test]
    fn blocks_equal_the_single_requests() {
        let bits = |b: Block| [b.d0, b.d1.0, b.d1.1, b.d2, b.d3.0, b.d3.1, b.d4].map(f32::to_bits);
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
            let streams = PixelStreams::new(kind, 7, 31_337);
            let hashed = (0..300u64).map(|k| mix64(k) as u32);
            for index in [0u32, 1, 2, 3, 64, 1000, u32::MAX]
                .into_iter()
                .chain(hashed)
            {
                for s in [streams.sampler(index), Sampler::new(kind, 7, 31_337, index)] {
                    for first in 0..2 * SHARED_DIMENSIONS as u32 {
                        let single = Block {
                            d0: s.get_1d_at(first),
                            d1: s.get_2d_at(first + 1),
                            d2: s.get_1d_at(first + 2),
                            d3: s.get_2d_at(first + 3),
                            d4: s.get_1d_at(first + 4),
                        };
                        for avx2 in [s.avx2, false] {
                            let block = Sampler { avx2, ..s.clone() }.get_block_at(first);
                            assert_eq!(bits(block), bits(single), "{kind:?} {index} {first}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn reserved_dimensions_read_later_equal_the_sequential_ones() {
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
            let mut a = Sampler::new(kind, 9, 1234, 77);
            let mut b = a.clone();
            let seq = (a.get_1d(), a.get_2d(), a.get_1d(), a.get_2d());
            let first = b.reserve(4);
            let after = b.get_1d();
            assert_eq!(after, a.get_1d(), "{kind:?}: the dimension after the block");
            let lazy = (
                b.get_1d_at(first),
                b.get_2d_at(first + 1),
                b.get_1d_at(first + 2),
                b.get_2d_at(first + 3),
            );
            assert_eq!(seq, lazy, "{kind:?}");
        }
    }

    /// A pixel's shared streams give each sample the numbers of its own stream, bit for bit,
    /// in the shared dimensions and past them, 1D and 2D, for both samplers.
    #[test]
    fn pixel_streams_give_each_samples_own_numbers() {
        for kind in [SamplerKind::Sobol, SamplerKind::Independent] {
            let streams = PixelStreams::new(kind, 42, 9_001);
            for index in [0u32, 1, 7, 64, 1000, u32::MAX] {
                let (mut shared, mut own) =
                    (streams.sampler(index), Sampler::new(kind, 42, 9_001, index));
                for d in 0..2 * SHARED_DIMENSIONS as u32 {
                    if d % 3 == 0 {
                        assert_eq!(
                            shared.get_1d().to_bits(),
                            own.get_1d().to_bits(),
                            "{kind:?} {index} {d}"
                        );
                    } else {
                        let (a, b) = (shared.get_2d(), own.get_2d());
                        assert_eq!(
                            (a.0.to_bits(), a.1.to_bits()),
                            (b.0.to_bits(), b.1.to_bits())
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn shortcuts_equal_the_plain_owen_scrambles() {
        let fixed = [(0u32, 1u32), (5, 77), (1234, 0xdead_beef), (u32::MAX, 3)];
        let hashed = (0..4096u64).map(|k| {
            let h = mix64(k);
            (h as u32, (h >> 32) as u32)
        });
        for (i, seed) in fixed.into_iter().chain(hashed) {
            assert_eq!(scrambled_dim0(i, seed), owen_scramble(sobol_dim0(i), seed));
            let seed_y = seed.wrapping_mul(0x2545_f491);
            assert_eq!(
                scrambled_dims_01(i.reverse_bits(), seed, seed_y),
                (
                    owen_scramble(sobol_dim0(i), seed),
                    owen_scramble(sobol_dim1(i), seed_y)
                )
            );
            let s = Sampler::new(SamplerKind::Sobol, 0, 0, i);
            assert_eq!(s.shuffled_index(seed), owen_scramble(i, seed));
        }
    }

    #[test]
    fn sobol_dim1_matches_known_values() {
        // Sobol's second dimension in natural (not Gray-code) index order.
        let expect = [0.0, 0.5, 0.75, 0.25, 0.625, 0.125, 0.375, 0.875];
        for (i, e) in expect.iter().enumerate() {
            let x = sobol_dim1(i as u32) as f64 / 2f64.powi(32);
            assert_eq!(x, *e, "index {i}");
        }
    }

    #[test]
    fn scrambled_prefixes_are_stratified_nets() {
        // Every power-of-two prefix of a 2D request is a (0,m,2)-net: with 2^m points each
        // elementary interval of area 2^-m holds exactly one point.
        for m in 1..=8u32 {
            let n = 1usize << m;
            for split in 0..=m {
                let (bx, by) = (1usize << split, 1usize << (m - split));
                let mut seen = vec![0u8; n];
                for i in 0..n {
                    let mut s = Sampler::new(SamplerKind::Sobol, 3, 17, i as u32);
                    s.get_1d();
                    let (u, v) = s.get_2d();
                    let cell = (u * bx as f32) as usize * by + (v * by as f32) as usize;
                    seen[cell] += 1;
                }
                assert!(seen.iter().all(|&c| c == 1), "m={m} split={split}");
            }
        }
    }

    #[test]
    fn streams_are_pure_functions_of_their_keys() {
        let draw = |kind, index| {
            let mut s = Sampler::new(kind, 5, 1234, index);
            (s.get_1d(), s.get_2d(), s.get_1d())
        };
        for kind in [SamplerKind::Independent, SamplerKind::Sobol] {
            assert_eq!(draw(kind, 9), draw(kind, 9));
            assert_ne!(draw(kind, 9), draw(kind, 10));
        }
    }

    #[test]
    fn both_samplers_have_uniform_means() {
        // Mean of 4096 draws of 8 dimensions: 0.5 within 5 standard errors (1/sqrt(12 n)).
        for kind in [SamplerKind::Independent, SamplerKind::Sobol] {
            let n = 4096;
            let mut sums = [0.0f64; 8];
            for pixel in 0..4u64 {
                for i in 0..n {
                    let mut s = Sampler::new(kind, 1, pixel, i);
                    for (d, sum) in sums.iter_mut().enumerate() {
                        let x = if d % 2 == 0 { s.get_1d() } else { s.get_2d().1 };
                        assert!((0.0..1.0).contains(&x));
                        *sum += x as f64;
                    }
                }
            }
            let count = (4 * n) as f64;
            let se = (1.0 / (12.0 * count)).sqrt();
            for (d, sum) in sums.iter().enumerate() {
                let z = (sum / count - 0.5) / se;
                assert!(z.abs() < 5.0, "{kind:?} dimension {d}: z = {z}");
            }
        }
    }
}
