import subprocess
import sys



def _run(*args):
    return subprocess.run([sys.executable, "-m", "xrobot.cli", *args], capture_output=True, text=True)


def test_unknown_robot_is_one_line_error():
    r = _run("collect", "--robot", "Robby", "--episodes", "1")
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == (
        "xrobot collect: error: unknown robot 'Robby'; valid choices: Sawyer, UR5e, Panda, IIWA, Jaco, Kinova3")


def test_task_out_of_range():
    r = _run("collect", "--robot", "UR5e", "--tasks", "12")
    assert r.returncode == 2 and "task id 12 out of range; valid task ids: 0-8" in r.stderr


def test_help_lists_commands():
    r = _run("--help")
    assert r.returncode == 0 and "collect" in r.stdout
