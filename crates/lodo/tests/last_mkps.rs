//! `Odometry::last_mkps`: the MKP rows a pair's estimate came from, for the methods that make them, on real
//! frames (kitti-mini 04; skipped when kitti-mini is absent).
#![allow(clippy::unwrap_used)]

fn first_scans(n: usize) -> Option<Vec<(Vec<[f32; 4]>, f64)>> {
    let root = lodo_kitti::testdata::kitti_mini_or_skip("last_mkps")?;
    let sequence = lodo_kitti::Sequence::open(&root, "04").unwrap();
    Some((0..n).map(|i| (sequence.scan(i).unwrap().points, sequence.times_s().unwrap()[i])).collect())
}

#[test]
fn the_mkp_methods_keep_the_rows_of_their_last_pair_and_icp_has_none() {
    let Some(scans) = first_scans(3) else { return };
    let config = lodo::OdometryConfig::default();
    let mut mkp = lodo::Odometry::new(lodo::Method::MkpRansac, &config).unwrap();
    let mut icp = lodo::Odometry::new(lodo::Method::IcpPo2pl, &config).unwrap();
    for (k, (points, stamp_s)) in scans.iter().enumerate() {
        let step = mkp.push(points, *stamp_s).unwrap();
        icp.push(points, *stamp_s).unwrap();
        assert!(icp.last_mkps().is_none(), "ICP makes no MKPs");
        let Some(motion) = step.next_from_prev else {
            assert!(mkp.last_mkps().is_none(), "no pair before the second scan");
            continue;
        };
        let rows = mkp.last_mkps().unwrap_or_else(|| panic!("pair {k}: no MKPs kept"));
        // Real highway frames, 1.3 m apart: hundreds of MKPs, of which the pair's RANSAC motion fits a good share
        // (measured: 221 of 634 for the first pair; the front end's good share on kitti-mini is about 40 %).
        let fits = rows.iter().filter(|r| lodo::lodo_mkp::residual_m(r, &motion) < 0.3).count();
        assert!(fits > 100 && fits * 4 > rows.len(), "pair {k}: {fits} of {} rows fit", rows.len());
    }
}
