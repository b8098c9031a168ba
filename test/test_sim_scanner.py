"""Scanner ray casting: points on the true surfaces within noise, occlusion, frustum, holes."""
import numpy as np
import pytest
import yaml

from lsmetro_ros.core.se3 import make_transform, transform_points
from lsmetro_ros.errors import FileFormatError
from lsmetro_ros.sim import scene as sc
from lsmetro_ros.sim.scanner import (
    CLOUD_DTYPE,
    Scanner,
    sphere_spacing_length,
    vdi2634_test,
)
from lsmetro_ros.sim.scenario import config_dir

GOCATOR = config_dir() / 'instruments' / 'gocator3.yaml'
T_WS = make_transform(np.eye(3), [1.0, 2.0, 0.5])   # scanner looking down -z (world)


def _scene():
    # world: a plate 20 mm below the scanner origin with a 6 mm hole, a 12.7 mm ball on it
    ball = sc.Sphere([1.005, 2.0, 0.5], 0.00635, name='ball')
    plate = sc.PlanePatch([1.0, 2.0, 0.48], np.eye(3), (0.2, 0.2),
                          [sc.Hole(np.array([-0.012, 0.004]), 0.006, 1)], thickness=0.005,
                          name='plate')
    return [ball, plate], ball, plate


def _xyz(cloud):
    return np.stack([cloud['x'], cloud['y'], cloud['z']], 1).astype(np.float64)


def _spec(tmp, **acc):
    """The Gocator file with ``accuracy`` keys changed (a path)."""
    data = yaml.safe_load(GOCATOR.read_text())
    data['accuracy'].update(acc)
    p = tmp / 'scanner.yaml'
    p.write_text(yaml.safe_dump(data))
    return str(p)


@pytest.fixture(scope='module')
def scan(tmp_path_factory):
    # the per-point noise alone (the exposure's strain is tested on its own below)
    s = Scanner(_spec(tmp_path_factory.mktemp('spec'), per_scan_strain=0.0))
    surfaces, ball, plate = _scene()
    rng = np.random.default_rng(0)
    cloud, names, true_s = s.scan(T_WS, surfaces, rng, with_truth=True)
    return s, cloud, names, true_s, ball, plate


def test_cloud_layout_and_size(scan):
    s, cloud, _names, _, _, _ = scan
    assert cloud.dtype == CLOUD_DTYPE
    n_rays = s.ray_grid().shape[0]
    assert 100_000 < n_rays < 130_000             # 45 x 27 mm at 0.1 mm
    assert 0.9 * n_rays < len(cloud) < 1.05 * n_rays


def test_points_lie_on_true_surfaces_within_noise(scan):
    s, cloud, names, true_s, ball, _plate = scan
    p_w = transform_points(T_WS, _xyz(cloud))
    on_ball = names == 'ball'
    r = np.linalg.norm(p_w[on_ball] - ball.centre, axis=1) - ball.radius
    assert on_ball.sum() > 5000
    # noise along the ray: sigma = VDE 25 um / 2 (radial component is a bit smaller)
    assert abs(r.mean()) < 1e-6 and 0.7 * s.sigma < r.std() < 1.05 * s.sigma
    on_face = (names == 'plate') & (np.abs(p_w[:, 2] - 0.48) < 1e-3)
    dz = p_w[on_face, 2] - 0.48
    assert dz.std() == pytest.approx(s.sigma, rel=0.05)
    # noise-free points are exactly on the surfaces
    tw = transform_points(T_WS, true_s[on_ball])
    assert np.abs(np.linalg.norm(tw - ball.centre, axis=1) - ball.radius).max() < 1e-9


def test_occlusion_and_hole(scan):
    s, _cloud, names, true_s, ball, _plate = scan
    tw = transform_points(T_WS, true_s[names == 'plate'])
    apex = transform_points(T_WS, s.apex[None])[0]
    # no plate point in the ball's shadow (the segment apex -> point meets the ball)
    d = tw - apex
    dist = np.linalg.norm(d, axis=1)
    t_ball = ball.intersect(apex, d / dist[:, None])
    assert np.all(~(t_ball < dist - 1e-6))
    # no face point inside the hole; the hole's wall is seen (points below the face)
    face = tw[np.abs(tw[:, 2] - 0.48) < 1e-9]
    hole_c = np.array([0.988, 2.004])
    assert np.min(np.linalg.norm(face[:, :2] - hole_c, axis=1)) >= 0.003 - 1e-9
    # the wall is seen at ~85 deg incidence: dropped by max_incidence_deg (75)
    assert not np.any(names == 'plate/hole1')


def test_hole_wall_geometry():
    _, _, plate = _scene()
    hole_c = np.array([0.988, 2.004, 0.48])
    # oblique rays (45 deg) aimed at the hole centre hit its wall inside the plate thickness
    rng = np.random.default_rng(0)
    az = rng.uniform(0, 2 * np.pi, 200)
    d = np.stack([np.sin(0.785) * np.cos(az), np.sin(0.785) * np.sin(az),
                  -np.full(200, np.cos(0.785))], 1)
    origins = hole_c - 0.1 * d
    t, idx = sc.ray_cast(origins, d, [plate])
    hit = origins + t[:, None] * d
    assert np.all(idx == 0)
    assert np.allclose(np.linalg.norm(hit[:, :2] - hole_c[:2], axis=1), 0.003, atol=1e-9)
    assert np.all((hit[:, 2] < 0.48) & (hit[:, 2] > 0.48 - 0.005))
    n = plate.normal_at(hit)
    assert np.allclose(np.einsum('ij,ij->i', n, hit - np.r_[hole_c[:2], 0] * [1, 1, 0]
                                 - [0, 0, 1] * hit[:, 2:3]), -0.003, atol=1e-9)


def test_frustum_limits(scan):
    s, cloud, names, true_s, _, _ = scan
    real = names != ''
    assert s.in_frustum(true_s[real]).all()
    assert s.in_frustum(_xyz(cloud)[~real]).all()      # outliers inside the frustum too
    frac = (~real).mean()
    assert frac == pytest.approx(s.outlier_fraction, rel=0.3)
    # a plane beyond the depth range is not seen
    far = sc.PlanePatch([1.0, 2.0, 0.5 - 0.05], np.eye(3), (0.3, 0.3))
    assert len(s.scan(T_WS, [far], np.random.default_rng(1))) == 0
    near = sc.PlanePatch([1.0, 2.0, 0.5 - 0.04], np.eye(3), (0.3, 0.3))
    cl = s.scan(T_WS, [near], np.random.default_rng(1))
    extent = np.ptp(_xyz(cl), axis=0)
    scale = (s.standoff + 0.04) / s.standoff   # the frustum widens with depth
    assert extent[0] == pytest.approx(s.fov[0] * scale, rel=0.02)
    assert extent[1] == pytest.approx(s.fov[1] * scale, rel=0.03)


def test_occluder_before_the_depth_range_blocks_the_view():
    s = Scanner(str(GOCATOR), grid_spacing_m=5e-4)
    surfaces, _, _ = _scene()
    assert len(s.scan(T_WS, surfaces, np.random.default_rng(3))) > 1000
    # a small opaque plate 100 mm above the scanner origin (between sensor and volume)
    shield = sc.PlanePatch([1.0, 2.0, 0.6], np.eye(3), (0.05, 0.05), name='shield')
    _cl, names, _ = s.scan(T_WS, surfaces + [shield], np.random.default_rng(3), with_truth=True)
    assert np.all(names == '')     # only the sparse outliers remain


def test_grazing_incidence_dropped():
    s = Scanner(str(GOCATOR))
    R = sc.orthonormal_frame([0.0, np.sin(np.deg2rad(80)), np.cos(np.deg2rad(80))])
    steep = sc.PlanePatch([1.0, 2.0, 0.5], R, (0.3, 0.3))
    cl = s.scan(T_WS, [steep], np.random.default_rng(1))
    assert len(cl) < 0.01 * s.ray_grid().shape[0]   # only outliers


def test_max_points_and_grid_options():
    s = Scanner(str(GOCATOR), grid_spacing_m=5e-4, max_points=500)
    surfaces, _, _ = _scene()
    cl = s.scan(T_WS, surfaces, np.random.default_rng(2))
    assert 500 <= len(cl) < 520
    assert s.ray_grid().shape[0] == 91 * 55


def test_deterministic():
    s = Scanner(str(GOCATOR), grid_spacing_m=5e-4)
    surfaces, _, _ = _scene()
    a = s.scan(T_WS, surfaces, np.random.default_rng(7))
    b = s.scan(T_WS, surfaces, np.random.default_rng(7))
    c = s.scan(T_WS, surfaces, np.random.default_rng(8))
    assert np.array_equal(a, b) and not np.array_equal(a['z'][:100], c['z'][:100])


@pytest.mark.parametrize('mutate,match', [
    (lambda d: d.update(fov_m=[0.045]), r"key 'fov_m': expected a list of 2"),
    (lambda d: d.update(depth_range_m=0), r"key 'depth_range_m': expected a positive"),
    (lambda d: d.update(standoff_m=0.02), r"key 'standoff_m': expected more than half"),
    (lambda d: d['accuracy'].pop('vde_m'), r"accuracy.vde_m"),
    (lambda d: d.update(grid_spacing_m=0.02), r"grid_spacing_m.*fewer than 4 points"),
    (lambda d: d.update(outlier_fraction=0.9), r"outlier_fraction': expected a number <= 0.5"),
])
def test_wrong_scanner_spec_refused(tmp_path, mutate, match):
    data = yaml.safe_load(GOCATOR.read_text())
    mutate(data)
    p = tmp_path / 'scanner.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=match):
        Scanner(str(p))


def test_per_scan_rigid_error_option(tmp_path):
    data = yaml.safe_load(GOCATOR.read_text())
    data['accuracy']['per_scan_translation_m'] = 5e-6
    p = tmp_path / 'scanner.yaml'
    p.write_text(yaml.safe_dump(data))
    s = Scanner(str(p), grid_spacing_m=5e-4)
    ball = sc.Sphere([1.0, 2.0, 0.5], 0.00635, name='ball')
    shifts = []
    for k in range(200):
        cl, names, true_s = s.scan(T_WS, [ball], np.random.default_rng(k), with_truth=True)
        m = names == 'ball'
        shifts.append((_xyz(cl)[m] - true_s[m]).mean(0))
    # the mean shift of a scan is its rigid error (the point noise averages out)
    assert np.std(shifts, axis=0) == pytest.approx([5e-6] * 3, rel=0.2)
    data['accuracy']['per_scan_rotation_deg'] = 5
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(FileFormatError, match=r"accuracy.per_scan_rotation_deg': expected a "
                       r"number <= 1"):
        Scanner(str(p))


def test_strain_of_an_exposure(tmp_path):
    s = Scanner(_spec(tmp_path, per_scan_strain=4e-4), grid_spacing_m=5e-4)
    assert s.strain_sigma == 4e-4
    plate = sc.PlanePatch([1.0, 2.0, 0.49], np.eye(3), (0.2, 0.2), name='plate')
    rows = []
    for k in range(300):
        cl, names, true_s = s.scan(T_WS, [plate], np.random.default_rng(k), with_truth=True)
        m = names == 'plate'
        d, t = _xyz(cl)[m], true_s[m]
        # the strain moves a point by E p: fit E's x row from the plane's points (z ~ const)
        A = np.c_[t[:, 0], t[:, 1], t[:, 2]]
        rows.append(np.linalg.lstsq(A, (d - t)[:, 0], rcond=None)[0])
    rows = np.array(rows)
    # E_xx ~ N(0, s^2), E_xy ~ N(0, s^2 / 2), symmetric (the y row gives E_yx = E_xy)
    assert np.std(rows[:, 0]) == pytest.approx(4e-4, rel=0.15)
    assert np.std(rows[:, 1]) == pytest.approx(4e-4 / np.sqrt(2), rel=0.15)


@pytest.mark.parametrize('name,n', [('gocator3', 150), ('gocator3210', 150)])
def test_vdi2634_sphere_spacing_gives_the_data_sheet_figure(name, n):
    """The instrument file's VDI/VDE figure, read as 2 sigma of the sphere-spacing error SD
    of two balls in one view (at 0.3 x the volume diagonal), is what a simulated 2634-2 test
    of the scanner alone measures; the probing size and form errors stay within it."""
    s = Scanner(str(config_dir() / 'instruments' / f'{name}.yaml'))
    vde = s.sigma * s.spec.coverage_k
    r = vdi2634_test(s, np.random.default_rng(11), n_placements=n)
    assert r['length_m'] == pytest.approx(sphere_spacing_length(s))
    # 150 placements: 2 x RMS known to ~6 % (1 sigma)
    assert 0.8 * vde < r['SD_2sigma'] < 1.2 * vde, r['SD_2sigma']
    assert r['PS_2sigma'] < vde and r['PF_2sigma'] < vde
    # without the strain the per-point noise alone leaves SD far below the figure
    s.strain_sigma = 0.0
    r0 = vdi2634_test(s, np.random.default_rng(11), n_placements=20)
    assert r0['SD_2sigma'] < 0.1 * vde


def test_exposure_covariance_matches_the_draws():
    """Monte Carlo check of core.sphere_fit.exposure_covariance against sim's draws."""
    from lsmetro_ros.core.sphere_fit import exposure_covariance
    from lsmetro_ros.sim.scanner import draw_strain

    c = np.array([[-0.017, 0.007, -0.003], [0.012, -0.008, 0.004], [0.001, 0.010, 0.006]])
    rng = np.random.default_rng(5)
    d = np.array([(c @ draw_strain(rng, 3e-4).T).reshape(-1) for _ in range(20000)])
    C = exposure_covariance(c, strain_sigma=3e-4)
    emp = np.cov(d.T)
    scale = np.sqrt(np.outer(np.diag(C), np.diag(C)))
    assert np.abs(emp - C).max() < 0.05 * scale.max()
    with pytest.raises(Exception, match='strain_sigma'):
        exposure_covariance(c, strain_sigma=-1.0)


def test_plane_exposure_covariance_matches_the_draws():
    """Monte Carlo check of core.sphere_fit.plane_exposure_covariance: a plane of points
    strained by sim's draws, refitted; tilt and offset at the plate point against it."""
    from lsmetro_ros.core.sphere_fit import plane_exposure_covariance
    from lsmetro_ros.sim.scanner import draw_strain

    rng = np.random.default_rng(7)
    n = np.array([0.2, -0.1, 1.0])
    n /= np.linalg.norm(n)
    u = np.cross(n, [1.0, 0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    p0 = np.array([0.004, -0.003, -0.012])
    g = np.linspace(-0.015, 0.015, 7)
    pts = np.array([p0 + a * u + b * v for a in g for b in g])
    pm = pts.mean(axis=0)
    dn, do = [], []
    for _ in range(6000):
        q = pts + pts @ draw_strain(rng, 3e-4).T
        m = q.mean(axis=0)
        nn = np.linalg.svd(q - m)[2][2]
        nn *= np.sign(nn @ n)
        dn.append(nn - n)
        do.append(nn @ (m - pm))        # the refitted plane's offset at the plate point
    cov_n, var_o = plane_exposure_covariance(pm, n, strain_sigma=3e-4)
    emp = np.cov(np.array(dn).T)
    assert np.abs(emp - cov_n).max() < 0.08 * np.abs(cov_n).max()
    assert np.isclose(np.var(do), var_o, rtol=0.1)
