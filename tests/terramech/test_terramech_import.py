"""terramech is importable on a rover stack without vision, simulation or plotting libraries."""
import subprocess
import sys


def test_import_pulls_in_no_cv2_pybullet_matplotlib():
    code = (
        "import sys, terramech\n"
        "from terramech import Soil, Wheel, solve_load, wheel_forces, load_soil, bekker_static_sinkage\n"
        "heavy = sorted(m for m in ('cv2', 'pybullet', 'matplotlib') if m in sys.modules)\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_names_exist():
    import terramech

    for name in terramech.__all__:
        assert hasattr(terramech, name), name
    assert callable(terramech.symbolic.wheel_forces_casadi)
    assert callable(terramech.bench.run)
