use super::*;
use crate::controller::EmbeddedController;
use crate::norm::EPSILON;
use rand_core::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

fn fill(rng: &mut Xoshiro256PlusPlus, xs: &mut [f32], scale: f32) {
    for x in xs {
        *x = ((rng.next_u32() >> 8) as f32 / (1u32 << 24) as f32 * 2.0 - 1.0) * scale;
    }
}

fn random_normalizer<const N: usize>(rng: &mut Xoshiro256PlusPlus, eps: f32) -> Normalizer<N> {
    let mut mean = [0.0; N];
    let mut std = [0.0; N];
    fill(rng, &mut mean, 3.0);
    fill(rng, &mut std, 2.0);
    std.iter_mut().for_each(|s| *s = s.abs());
    std[N - 1] = 0.0; // a constant feature
    Normalizer::new(mean, std, eps).unwrap()
}

fn random_mlp<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    rng: &mut Xoshiro256PlusPlus,
    m: &mut Mlp<I, H1, H2, O>,
) {
    fill(rng, m.l1.weight.as_flattened_mut(), 0.5);
    fill(rng, &mut m.l1.bias, 0.1);
    fill(rng, m.l2.weight.as_flattened_mut(), 0.3);
    fill(rng, &mut m.l2.bias, 0.1);
    fill(rng, m.l3.weight.as_flattened_mut(), 0.3);
    fill(rng, &mut m.l3.bias, 0.1);
    m.l1.weight[0][0] = -0.0; // the sign of zero survives
}

/// Random weights and statistics; `O` must be 10 or 13.
pub(crate) fn random<const O: usize, const H1: usize, const H2: usize, const P1: usize, const P2: usize>(
    seed: u64,
    c: &mut Controller<O, H1, H2, P1, P2>,
) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    random_mlp(&mut rng, &mut c.dynamics.net);
    random_mlp(&mut rng, &mut c.policy.mean);
    c.dynamics.net.hidden = Activation::Relu;
    c.dynamics.net.output = Activation::Identity;
    c.policy.mean.hidden = Activation::Tanh;
    c.policy.mean.output = Activation::Tanh;
    c.dynamics.input = random_normalizer(&mut rng, EPSILON);
    c.dynamics.delta = random_normalizer(&mut rng, 1e-6);
    c.policy.obs_norm = random_normalizer(&mut rng, 1e-5);
    c.policy.obs = if O == 13 { ObservationKind::Reacher13 } else { ObservationKind::Reacher10 };
    c.policy_std = [0.7, 1.3];
    c.geometry = ArmGeometry::new(0.1, 0.11, 0.01).unwrap();
    c.bounds = ActionBounds::new([-1.0, -2.0], [1.0, 0.5]).unwrap();
    c.dt = 0.02;
}

fn bits<const I: usize, const H1: usize, const H2: usize, const O: usize>(
    m: &Mlp<I, H1, H2, O>,
) -> impl Iterator<Item = u32> + '_ {
    let l1 = m.l1.weight.as_flattened().iter().chain(&m.l1.bias);
    let l2 = m.l2.weight.as_flattened().iter().chain(&m.l2.bias);
    let l3 = m.l3.weight.as_flattened().iter().chain(&m.l3.bias);
    l1.chain(l2).chain(l3).map(|v| v.to_bits())
}

fn fix_header_crc(b: &mut [u8]) {
    let crc = crc32(&b[..OFF_HEADER_CRC]);
    b[OFF_HEADER_CRC..HEADER_LEN].copy_from_slice(&crc.to_le_bytes());
}
fn fix_payload_crc(b: &mut [u8]) {
    let n = b.len();
    let crc = crc32(&b[HEADER_LEN..n - CRC_LEN]);
    b[n - CRC_LEN..].copy_from_slice(&crc.to_le_bytes());
}
fn put_u16(b: &mut [u8], off: usize, v: u16) {
    b[off..off + 2].copy_from_slice(&v.to_le_bytes());
}
fn put_u32(b: &mut [u8], off: usize, v: u32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}
fn put_f32(b: &mut [u8], off: usize, v: f32) {
    b[off..off + 4].copy_from_slice(&v.to_le_bytes());
}
fn check(b: &[u8]) -> Result<BlobView<'_>, BlobError> {
    BlobView::new_checked(b)
}

// The test controller and its blob.
pub(crate) type Small = Controller<13, 16, 16, 8, 8>;
pub(crate) const SMALL_LEN: usize = encoded_len::<13, 16, 16, 8, 8>();
/// Payload offset of the first dynamics weight (after 2x8 + 2x4 + 2x13 statistics).
const FIRST_WEIGHT: usize = HEADER_LEN + 4 * (16 + 8 + 26);
/// Payload offset of the observation std (after input and delta stats and obs mean).
const OBS_STD: usize = HEADER_LEN + 4 * (16 + 8 + 13);

fn small_blob() -> (Small, [u8; SMALL_LEN]) {
    let mut c = Small::ZERO;
    random(7, &mut c);
    let mut buf = [0u8; SMALL_LEN];
    assert_eq!(write(&c, &mut buf), Ok(SMALL_LEN));
    (c, buf)
}

/// Fuzz finding 1 (fuzz/regressions/blob/finding-1-activation-checked-before-shapes): a
/// blob with both a bad policy layer shape and a bad activation code reports the shape,
/// as docs/blob-format.md orders the checks.
#[test]
fn shapes_are_checked_before_activation_codes() {
    let (_, mut buf) = small_blob();
    put_u16(&mut buf, OFF_POLICY + 26, 35723);
    put_u32(&mut buf, OFF_POLICY + 4, 3_553_866_195);
    fix_header_crc(&mut buf);
    assert_eq!(
        check(&buf).err(),
        Some(BlobError::ShapeMismatch {
            network: Network::Policy,
            layer: 1,
            expected: [3_553_866_195, 8],
            found: [8, 8]
        })
    );
}

#[test]
fn crc32_test_vector() {
    assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    assert_eq!(crc32(b""), 0);
    assert_eq!(crc32(b"The quick brown fox jumps over the lazy dog"), 0x414F_A339);
    let mut c = Crc32::new();
    c.update(b"1234");
    c.update(b"56789");
    assert_eq!(c.finish(), 0xCBF4_3926);
}

#[test]
fn round_trip_is_bit_exact() {
    let (c, buf) = small_blob();
    let v = check(&buf).unwrap();
    assert_eq!(v.as_bytes().len(), SMALL_LEN);
    assert_eq!(v.version(), VERSION);
    assert_eq!(v.observation_kind(), ObservationKind::Reacher13);
    assert_eq!(v.observation_size(), 13);
    assert_eq!(v.dt().to_bits(), 0.02f32.to_bits());
    assert_eq!(v.geometry(), c.geometry);
    assert_eq!(v.bounds(), c.bounds);
    assert_eq!(v.policy_std().get(), c.policy_std);
    assert_eq!(v.eps(), [EPSILON, 1e-6, 1e-5]);
    assert_eq!(v.payload_crc(), u32::from_le_bytes(buf[SMALL_LEN - 4..].try_into().unwrap()));
    let d = v.dynamics_shape();
    let ls = |a: u32, b: u32| LayerShape { inputs: a, outputs: b };
    assert_eq!(d.layers, [ls(8, 16), ls(16, 16), ls(16, 4)]);
    assert_eq!((d.hidden, d.output), (Activation::Relu, Activation::Identity));
    let p = v.policy_shape();
    assert_eq!(p.layers, [ls(13, 8), ls(8, 8), ls(8, 2)]);
    assert_eq!((p.hidden, p.output), (Activation::Tanh, Activation::Tanh));

    let mut l = Small::ZERO;
    v.load_into(&mut l).unwrap();
    // Field by field (PartialEq covers the derived 1/(σ+ε) too), then bit by bit.
    assert_eq!(l.dynamics.input, c.dynamics.input);
    assert_eq!(l.dynamics.delta, c.dynamics.delta);
    assert_eq!(l.policy.obs_norm, c.policy.obs_norm);
    assert_eq!(l.policy.obs, c.policy.obs);
    assert_eq!(l.dynamics.net, c.dynamics.net);
    assert_eq!(l.policy.mean, c.policy.mean);
    assert_eq!((l.policy_std, l.geometry, l.bounds, l.dt), (c.policy_std, c.geometry, c.bounds, c.dt));
    assert_eq!(l, c);
    assert!(bits(&l.dynamics.net).eq(bits(&c.dynamics.net)));
    assert!(bits(&l.policy.mean).eq(bits(&c.policy.mean)));
    assert_eq!(l.dynamics.net.l1.weight[0][0].to_bits(), (-0.0f32).to_bits());
    let stats = |c: &Small| {
        let (i, d, o) = (&c.dynamics.input, &c.dynamics.delta, &c.policy.obs_norm);
        let all = i.mean().iter().chain(i.std()).chain(d.mean()).chain(d.std());
        let all = all.chain(o.mean()).chain(o.std()).map(|v| v.to_bits());
        all.fold(0u64, |h, b| h.rotate_left(5) ^ u64::from(b))
    };
    assert_eq!(stats(&l), stats(&c));
    // Writing the loaded controller gives the same bytes.
    let mut again = [0u8; SMALL_LEN];
    assert_eq!(write(&l, &mut again), Ok(SMALL_LEN));
    assert_eq!(again, buf);
    // A larger buffer is fine: write uses its front.
    let mut big = [0xAAu8; SMALL_LEN + 9];
    assert_eq!(write(&c, &mut big), Ok(SMALL_LEN));
    assert_eq!(big[..SMALL_LEN], buf);
}

/// The byte positions of docs/blob-format.md, as literal numbers.
#[test]
fn layout_matches_the_spec() {
    let (c, b) = small_blob();
    let u16_at = |o: usize| u16::from_le_bytes([b[o], b[o + 1]]);
    let u32_at = |o: usize| u32::from_le_bytes([b[o], b[o + 1], b[o + 2], b[o + 3]]);
    let f32_at = |o: usize| f32::from_bits(u32_at(o));
    assert_eq!(SMALL_LEN, 3080);
    assert_eq!(&b[..8], b"HCMPCBLB");
    assert_eq!([u16_at(8), u16_at(10), u16_at(12), u16_at(14), u16_at(16), u16_at(18)], [1, 0, 4, 2, 1, 13]);
    assert_eq!([f32_at(20), f32_at(24), f32_at(28), f32_at(32)], [0.02, 0.1, 0.11, 0.01]);
    assert_eq!([f32_at(36), f32_at(40), f32_at(44), f32_at(48)], [-1.0, -2.0, 1.0, 0.5]);
    assert_eq!([f32_at(52), f32_at(56)], [0.7, 1.3]);
    assert_eq!([f32_at(60), f32_at(64), f32_at(68)], [EPSILON, 1e-6, 1e-5]);
    let dynamics: [u32; 6] = core::array::from_fn(|k| u32_at(72 + 4 * k));
    assert_eq!(dynamics, [8, 16, 16, 16, 16, 4]);
    assert_eq!([u16_at(96), u16_at(98)], [1, 0]); // ReLU, identity
    let policy: [u32; 6] = core::array::from_fn(|k| u32_at(100 + 4 * k));
    assert_eq!(policy, [13, 8, 8, 8, 8, 2]);
    assert_eq!([u16_at(124), u16_at(126)], [2, 2]); // tanh, tanh
    assert_eq!(u32_at(128), crc32(&b[..128]));
    // Payload: statistics, then row-major weights and biases.
    assert_eq!(f32_at(132), c.dynamics.input.mean()[0]);
    assert_eq!(f32_at(132 + 4 * 8), c.dynamics.input.std()[0]);
    assert_eq!(f32_at(132 + 4 * 16), c.dynamics.delta.mean()[0]);
    assert_eq!(f32_at(132 + 4 * 24), c.policy.obs_norm.mean()[0]);
    assert_eq!(f32_at(132 + 4 * 37), c.policy.obs_norm.std()[0]);
    let w = 132 + 4 * 50;
    assert_eq!(f32_at(w + 4), c.dynamics.net.l1.weight[0][1]);
    assert_eq!(f32_at(w + 4 * 8), c.dynamics.net.l1.weight[1][0]);
    assert_eq!(f32_at(w + 4 * 128), c.dynamics.net.l1.bias[0]);
    assert_eq!(f32_at(w + 4 * (144 + 17)), c.dynamics.net.l2.weight[1][1]);
    let p = w + 4 * 484;
    assert_eq!(f32_at(p + 4 * 14), c.policy.mean.l1.weight[1][1]);
    assert_eq!(f32_at(3080 - 8), c.policy.mean.l3.bias[1]);
    assert_eq!(u32_at(3080 - 4), crc32(&b[132..3080 - 4]));
}

#[test]
fn embedded_profile_round_trip_and_length() {
    const N: usize = encoded_len::<13, 64, 64, 32, 32>();
    assert_eq!(N, 26_600);
    let mut c = EmbeddedController::ZERO;
    random(11, &mut c);
    let mut buf = [0u8; N];
    assert_eq!(write(&c, &mut buf), Ok(N));
    let mut l = EmbeddedController::ZERO;
    check(&buf).unwrap().load_into(&mut l).unwrap();
    assert_eq!(l, c);
    assert!(bits(&l.dynamics.net).eq(bits(&c.dynamics.net)));
    assert!(bits(&l.policy.mean).eq(bits(&c.policy.mean)));
}

#[test]
fn truncated_at_every_length() {
    const N: usize = encoded_len::<10, 2, 3, 2, 1>();
    let mut c = Controller::<10, 2, 3, 2, 1>::ZERO;
    random(3, &mut c);
    let mut buf = [0u8; N];
    assert_eq!(write(&c, &mut buf), Ok(N));
    assert!(check(&buf).is_ok());
    for len in 0..N {
        assert_eq!(check(&buf[..len]).err(), Some(BlobError::Truncated), "length {len}");
    }
    // And the writer refuses every too-short buffer.
    for len in 0..N {
        assert_eq!(write(&c, &mut buf[..len]), Err(BlobError::Truncated), "length {len}");
    }
}

#[test]
fn trailing_bytes() {
    let (_, buf) = small_blob();
    let mut longer = [0u8; SMALL_LEN + 1];
    longer[..SMALL_LEN].copy_from_slice(&buf);
    assert_eq!(check(&longer).err(), Some(BlobError::TrailingBytes));
}

#[test]
fn bad_magic() {
    let (_, mut buf) = small_blob();
    buf[0] = b'X';
    assert_eq!(check(&buf).err(), Some(BlobError::BadMagic));
    let (_, mut buf) = small_blob();
    buf[7] ^= 0x20;
    assert_eq!(check(&buf).err(), Some(BlobError::BadMagic));
    assert_eq!(check(b"NOTABLOBATALL").err(), Some(BlobError::BadMagic));
}

#[test]
fn unknown_version() {
    for v in [0u16, 2, 0xFFFF] {
        let (_, mut buf) = small_blob();
        put_u16(&mut buf, OFF_VERSION, v);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::UnsupportedVersion(v)));
        // Without the rest of the header too: the version is read first.
        assert_eq!(check(&buf[..10]).err(), Some(BlobError::UnsupportedVersion(v)));
    }
}

#[test]
fn unsupported_flags() {
    let (_, mut buf) = small_blob();
    put_u16(&mut buf, OFF_FLAGS, 1);
    fix_header_crc(&mut buf);
    assert_eq!(check(&buf).err(), Some(BlobError::UnsupportedFlags(1)));
}

#[test]
fn header_crc() {
    // Every single-bit flip of the covered header, and of the stored CRC.
    let (_, buf) = small_blob();
    for byte in OFF_FLAGS..HEADER_LEN {
        for bit in 0..8 {
            let mut b = buf;
            b[byte] ^= 1 << bit;
            assert_eq!(check(&b).err(), Some(BlobError::HeaderCrc), "byte {byte} bit {bit}");
        }
    }
}

#[test]
fn payload_crc() {
    let (_, buf) = small_blob();
    for byte in [HEADER_LEN, FIRST_WEIGHT + 1, SMALL_LEN - 5, SMALL_LEN - 4, SMALL_LEN - 1] {
        let mut b = buf;
        b[byte] ^= 0x01;
        assert_eq!(check(&b).err(), Some(BlobError::PayloadCrc), "byte {byte}");
    }
}

#[test]
fn bad_contract() {
    let cases: [(usize, u16, ContractField); 5] = [
        (OFF_STATE_DIM, 5, ContractField::StateDim),
        (OFF_ACTION_DIM, 1, ContractField::ActionDim),
        (OFF_OBS_KIND, 2, ContractField::ObservationKind),
        (OFF_OBS_KIND, 0x0101, ContractField::ObservationKind),
        // Reacher10 with the 13 values of the blob.
        (OFF_OBS_KIND, ObservationKind::Reacher10 as u16, ContractField::ObservationSize),
    ];
    for (off, v, field) in cases {
        let (_, mut buf) = small_blob();
        put_u16(&mut buf, off, v);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadContract(field)));
    }
    for dt in [0.0, -0.02, f32::NAN, f32::INFINITY] {
        let (_, mut buf) = small_blob();
        put_f32(&mut buf, OFF_DT, dt);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadContract(ContractField::ControlPeriod)));
    }
}

#[test]
fn shapes_differ_from_the_target() {
    let (_, buf) = small_blob();
    let v = check(&buf).unwrap();
    let mismatch =
        |network, layer, expected, found| Err(BlobError::ShapeMismatch { network, layer, expected, found });
    // The target is left untouched.
    let mut a = Controller::<13, 16, 8, 8, 8>::ZERO;
    random(1, &mut a);
    let before = a.clone();
    assert_eq!(v.load_into(&mut a), mismatch(Network::Dynamics, 1, [16, 8], [16, 16]));
    assert_eq!(a, before);
    let mut b = Controller::<13, 8, 16, 8, 8>::ZERO;
    assert_eq!(v.load_into(&mut b), mismatch(Network::Dynamics, 0, [8, 8], [8, 16]));
    assert_eq!(b, Controller::ZERO);
    let mut c = Controller::<13, 16, 16, 8, 4>::ZERO;
    assert_eq!(v.load_into(&mut c), mismatch(Network::Policy, 1, [8, 4], [8, 8]));
    let mut d = Controller::<10, 16, 16, 8, 8>::ZERO;
    assert_eq!(v.load_into(&mut d), mismatch(Network::Policy, 0, [10, 8], [13, 8]));
    let mut e = Controller::<13, 16, 16, 9, 8>::ZERO;
    assert_eq!(v.load_into(&mut e), mismatch(Network::Policy, 0, [13, 9], [13, 8]));
    assert_eq!(v.check_shapes::<13, 16, 16, 8, 8>(), Ok(()));
}

#[test]
fn shapes_inconsistent_within_the_blob() {
    let mismatch =
        |network, layer, expected, found| Some(BlobError::ShapeMismatch { network, layer, expected, found });
    // (offset, value, expected error)
    let cases = [
        (OFF_DYNAMICS, 9, mismatch(Network::Dynamics, 0, [8, 16], [9, 16])),
        (OFF_DYNAMICS + 8, 15, mismatch(Network::Dynamics, 1, [16, 16], [15, 16])),
        (OFF_DYNAMICS + 20, 5, mismatch(Network::Dynamics, 2, [16, 4], [16, 5])),
        (OFF_POLICY, 10, mismatch(Network::Policy, 0, [13, 8], [10, 8])),
        // A layer's outputs define the next layer's inputs: the mismatch is reported there.
        (OFF_POLICY + 12, u32::MAX, mismatch(Network::Policy, 2, [u32::MAX, 2], [8, 2])),
        (OFF_POLICY + 20, 3, mismatch(Network::Policy, 2, [8, 2], [8, 3])),
    ];
    for (off, v, err) in cases {
        let (_, mut buf) = small_blob();
        put_u32(&mut buf, off, v);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), err, "offset {off}");
    }
}

#[test]
fn hostile_shapes_do_not_overflow() {
    // Consistent but enormous shapes: the length arithmetic must not wrap.
    let (_, mut buf) = small_blob();
    for k in [1, 2] {
        put_u32(&mut buf, OFF_DYNAMICS + 8 * k - 4, u32::MAX);
        put_u32(&mut buf, OFF_DYNAMICS + 8 * k, u32::MAX);
    }
    fix_header_crc(&mut buf);
    assert_eq!(check(&buf).err(), Some(BlobError::Truncated));
}

#[test]
fn bad_activation() {
    let cases = [
        (OFF_DYNAMICS + 24, 3, Network::Dynamics),
        (OFF_DYNAMICS + 26, 0x0100, Network::Dynamics),
        (OFF_POLICY + 24, 0xFFFF, Network::Policy),
        (OFF_POLICY + 26, 7, Network::Policy),
    ];
    for (off, code, network) in cases {
        let (_, mut buf) = small_blob();
        put_u16(&mut buf, off, code);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadActivation { network, code }));
    }
}

#[test]
fn non_finite_weight() {
    let last_bias = SMALL_LEN - CRC_LEN - 4;
    for (off, v) in [
        (FIRST_WEIGHT, f32::NAN),
        (FIRST_WEIGHT + 4, f32::from_bits(0xFFC0_0001)), // a NaN with a payload
        (last_bias, f32::INFINITY),
        (HEADER_LEN, f32::NEG_INFINITY), // first statistic
    ] {
        let (_, mut buf) = small_blob();
        put_f32(&mut buf, off, v);
        fix_payload_crc(&mut buf);
        let offset = off as u32;
        assert_eq!(check(&buf).err(), Some(BlobError::NonFiniteWeight { offset }));
    }
}

#[test]
fn bad_normalizer() {
    // A negative std of the observation, of the dynamics input; payload CRC recomputed.
    for off in [OBS_STD + 8, HEADER_LEN + 4 * 8, HEADER_LEN + 4 * (16 + 4)] {
        let (_, mut buf) = small_blob();
        put_f32(&mut buf, off, -0.5);
        fix_payload_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(ConfigError::Normalizer)));
    }
    // A zero or denormal ε in the header.
    for (k, eps) in [(0, 0.0), (1, -1e-8), (2, 1e-45)] {
        let (_, mut buf) = small_blob();
        put_f32(&mut buf, OFF_EPS + 4 * k, eps);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(ConfigError::Normalizer)));
    }
}

#[test]
fn bad_geometry_bounds_and_std() {
    let cases = [
        (OFF_GEOMETRY, -0.1, ConfigError::Geometry),
        (OFF_GEOMETRY + 8, f32::NAN, ConfigError::Geometry),
        (OFF_LOW, 1.0, ConfigError::ActionBounds), // low == high
        (OFF_HIGH + 4, f32::INFINITY, ConfigError::ActionBounds),
        (OFF_STD, 0.0, ConfigError::PolicyStd),
        (OFF_STD + 4, -1.0, ConfigError::PolicyStd),
    ];
    for (off, v, e) in cases {
        let (_, mut buf) = small_blob();
        put_f32(&mut buf, off, v);
        fix_header_crc(&mut buf);
        assert_eq!(check(&buf).err(), Some(BlobError::BadParameter(e)), "offset {off}");
    }
}

#[test]
fn writer_refuses_what_the_reader_would() {
    let mut buf = [0u8; SMALL_LEN];
    // A zero controller (identity normalizers, Reacher contract) is a valid export; only
    // its observation layout must match O.
    let mut z = Small::ZERO;
    assert_eq!(write(&z, &mut buf), Err(BlobError::BadParameter(ConfigError::ObservationSize)));
    z.policy.obs = ObservationKind::Reacher13;
    let mut ok = [0u8; SMALL_LEN];
    assert_eq!(write(&z, &mut ok), Ok(SMALL_LEN));
    assert!(BlobView::new_checked(&ok).is_ok());
    let (c, _) = small_blob();
    let mut bad = c.clone();
    bad.policy.mean.l2.weight[3][4] = f32::NAN;
    assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::Weights)));
    let mut bad = c.clone();
    bad.policy.obs = ObservationKind::Reacher10;
    assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::ObservationSize)));
    let mut bad = c.clone();
    bad.policy_std = [1.0, 0.0];
    assert_eq!(write(&bad, &mut buf), Err(BlobError::BadParameter(ConfigError::PolicyStd)));
    let mut bad = c.clone();
    bad.dt = f32::NAN;
    assert_eq!(write(&bad, &mut buf), Err(BlobError::BadContract(ContractField::ControlPeriod)));
    // Zero-filled storage (what a `Zeroable` heap allocation gives) with only the checks
    // of `Controller::check` satisfied: its geometry and actuator range are refused.
    // SAFETY: Controller is Zeroable.
    let mut zeroed: Small = unsafe { core::mem::zeroed() };
    zeroed.policy.obs = ObservationKind::Reacher13;
    zeroed.policy_std = [1.0; 2];
    zeroed.dynamics.input = c.dynamics.input.clone();
    zeroed.dynamics.delta = c.dynamics.delta.clone();
    zeroed.policy.obs_norm = c.policy.obs_norm.clone();
    zeroed.dt = 0.02;
    assert_eq!(write(&zeroed, &mut buf), Err(BlobError::BadParameter(ConfigError::Geometry)));
    zeroed.geometry = ArmGeometry::REACHER;
    assert_eq!(write(&zeroed, &mut buf), Err(BlobError::BadParameter(ConfigError::ActionBounds)));
    assert_eq!(buf, [0u8; SMALL_LEN], "nothing written on refusal");
    zeroed.bounds = ActionBounds::UNIT;
    assert_eq!(write(&zeroed, &mut buf), Ok(SMALL_LEN));
}

#[test]
fn errors_display_and_source() {
    use core::fmt::Write;
    let errors = [
        BlobError::Truncated,
        BlobError::BadMagic,
        BlobError::UnsupportedVersion(9),
        BlobError::UnsupportedFlags(2),
        BlobError::HeaderCrc,
        BlobError::PayloadCrc,
        BlobError::ShapeMismatch { network: Network::Policy, layer: 1, expected: [8, 4], found: [8, 8] },
        BlobError::BadContract(ContractField::ObservationSize),
        BlobError::BadActivation { network: Network::Dynamics, code: 3 },
        BlobError::NonFiniteWeight { offset: 200 },
        BlobError::BadParameter(ConfigError::Normalizer),
        BlobError::TrailingBytes,
    ];
    for e in errors {
        let mut s = heapless::String::<128>::new();
        write!(s, "{e}").unwrap();
        assert!(!s.is_empty());
    }
    let mut s = heapless::String::<128>::new();
    write!(s, "{}", errors[6]).unwrap();
    assert_eq!(s.as_str(), "policy layer 1 is 8x8 (in x out), expected 8x4");
    assert!(core::error::Error::source(&errors[10]).is_some());
    assert!(core::error::Error::source(&errors[0]).is_none());
}

#[test]
fn a_blob_for_another_arm_is_refused_by_firmware_that_expects_reacher() {
    let mut c = Small::ZERO;
    random(7, &mut c);
    c.geometry = ArmGeometry::new(0.1, 0.12, 0.01).unwrap();
    let mut buf = [0u8; SMALL_LEN];
    write(&c, &mut buf).unwrap();
    let view = BlobView::new_checked(&buf).unwrap();
    let mut dst = Small::ZERO;
    let before = dst.clone();
    assert_eq!(
        view.load_into_for(&mut dst, &ArmGeometry::REACHER),
        Err(BlobError::BadParameter(ConfigError::GeometryMismatch))
    );
    assert_eq!(dst, before);
    assert!(view.load_into_for(&mut dst, &c.geometry).is_ok());
}
