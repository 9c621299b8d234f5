"""`pdgn render` and envs_jax.render: the recorded episode is the trainer's greedy evaluation of
the restored agent, the files have the frames and sizes asked for, the drawings show what the
state holds, and bad input is one line."""

import dataclasses
import json
import re
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgb
from matplotlib.patches import Circle
from PIL import Image

from envs_jax import render
from envs_jax.engagement import EngagementConfig
from envs_jax.fire import HIT, NO_FIRE
from envs_jax.goal import GoalConfig
from envs_jax.platform import PlatformConfig
from envs_jax.spread import SpreadConfig
from pdgn_jax.cli import main
from pdgn_jax.commands.render import record
from pdgn_jax.config import resolve
from pdgn_jax.driver.checkpoint import Checkpoints
from pdgn_jax.driver.rollout import restore_agent
from pdgn_jax.driver.runner import prepare_run_dir
from pdgn_jax.learner.trainer import Trainer

SEEDS = [3, 5]
RED = to_rgb(render.RED)  # fire rays; agents in collision
EPISODE = 7  # the checkpoint's episode counter


def write_run(path, config, seeds):
    """A run directory as `pdgn train` leaves it (config.json + an orbax checkpoint of the whole
    RunnerState), without paying for a compiled training chunk: the agents are the initial ones
    shifted by a per-seed offset, so that a restore that re-initialises or mixes up seeds shows."""
    prepare_run_dir(path, config, seeds)
    state = Trainer(config).init(seeds)
    offset = 0.05 * jnp.arange(1, len(seeds) + 1, dtype=jnp.float32)

    def shift(x):
        if not jnp.issubdtype(x.dtype, jnp.floating):
            return x
        return x + offset.reshape(-1, *([1] * (x.ndim - 1))).astype(x.dtype)

    agent = jax.tree.map(shift, state.seeds.agent)
    state = state.replace(
        seeds=state.seeds.replace(agent=agent), episode=jnp.asarray(EPISODE, jnp.int32)
    )
    checkpoints = Checkpoints(path, config.ckpt_keep)
    checkpoints.save(EPISODE, state)
    checkpoints.close()
    return path, config, state


@pytest.fixture(scope="module")
def spread_run(tmp_path_factory):
    return write_run(
        tmp_path_factory.mktemp("spread") / "run", resolve("spread", "pdgn", "smoke"), SEEDS
    )


@pytest.fixture(scope="module")
def scripted_run(tmp_path_factory):
    config = resolve("engagement", "os-scripted", "smoke")
    return write_run(tmp_path_factory.mktemp("engagement") / "run", config, [0])


def test_restores_exactly_the_saved_agent_of_the_chosen_seed(spread_run):
    path, config, saved = spread_run
    agent, episode = restore_agent(path, Trainer(config), SEEDS, 5)
    assert episode == EPISODE
    for got, want in zip(jax.tree.leaves(agent), jax.tree.leaves(saved.seeds.agent)):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want)[1])


def test_recorded_episode_is_the_greedy_evaluation_rollout(spread_run):
    path, config, saved = spread_run
    episode = record(path, config, SEEDS, 5, episode_seed=2)
    agent = jax.tree.map(lambda x: x[1], saved.seeds.agent)
    trainer = Trainer(config)
    traj, valid, reward = trainer.rollout(agent, jax.random.PRNGKey(2), 0.0, True)
    t = episode.num_steps
    assert t == trainer.env.max_steps and bool(valid.all())  # spread episodes never end early
    np.testing.assert_array_equal(episode.steps["kind"], traj.kind)
    np.testing.assert_allclose(episode.reward, np.mean(traj.reward, axis=1), rtol=1e-6)
    np.testing.assert_allclose(episode.reward.sum(), reward, rtol=1e-5)
    # spread observations hold the agent's own position in columns 2:4: the drawn states are the
    # rollout's, s_0 … s_{T−1} before each step and s_T after the last
    np.testing.assert_allclose(episode.states["agent_pos"][:t], traj.obs[:, :, 2:4], atol=1e-6)
    np.testing.assert_allclose(episode.states["agent_pos"][t], traj.next_obs[-1][:, 2:4], atol=1e-6)
    np.testing.assert_array_equal(episode.neighbors[:t], traj.neighbors)
    np.testing.assert_array_equal(episode.neighbor_mask[:t], traj.neighbor_mask)
    assert episode.states["landmark_pos"].shape == (t + 1, 5, 2)


def test_cli_spread_writes_the_gif_and_still(spread_run, capsys):
    path, _, _ = spread_run
    assert main(["render", str(path), "--seed", "5", "--every", "5", "--fps", "5"]) == 0
    out = capsys.readouterr().out
    gif, png = path / "render-seed5.gif", path / "render-seed5.png"
    assert f"-> {gif} (6 frames)" in out
    with Image.open(gif) as im:
        assert im.n_frames == len(render.frame_indices(25, 5)) == 6  # s_0, s_5, …, s_25
        assert im.size == (640, 448)  # 8.0 × 5.6 in at 80 dpi
        assert im.info["duration"] == 200 and im.info["loop"] == 0
    with Image.open(png) as im:
        assert im.size == (880, 616)  # 110 dpi


# ~15-40 s of whole-program compiles: slow suite (the default suite's 10-minute budget)
@pytest.mark.slow
def test_cli_engagement_scripted_run(scripted_run, tmp_path, capsys):
    path, config, _ = scripted_run
    gif = tmp_path / "scripted.gif"
    assert main(["render", str(path), "--out", str(gif), "--every", "3", "--dpi", "50"]) == 0
    out = capsys.readouterr().out
    steps = int(re.search(r"seed 0, (\d+) steps", out).group(1))
    assert 1 <= steps <= 20  # the smoke env: 20 steps at most, fewer if every target falls
    with Image.open(gif) as im:
        assert im.n_frames == len(render.frame_indices(steps, 3))
        assert im.size == (500, 340)  # 10 × 6.8 in at 50 dpi
    assert gif.with_suffix(".png").stat().st_size > 10_000


def one_line_error(capsys, argv, needle):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("pdgn: error:") and needle in err[0], err


def test_bad_input_is_one_line(spread_run, tmp_path, capsys):
    path, config, _ = spread_run
    one_line_error(capsys, ["render", str(tmp_path / "nope")], "does not exist")
    one_line_error(capsys, ["render", str(tmp_path)], "is not a run directory")
    one_line_error(capsys, ["render", str(path), "--seed", "4"], "seed 4 is not in")
    one_line_error(capsys, ["render", str(path), "--out", "x.mp4"], "the animation is a .gif")
    one_line_error(capsys, ["render", str(path), "--every", "0"], "need --every >= 1")
    fresh = tmp_path / "fresh"
    prepare_run_dir(fresh, config, SEEDS)
    one_line_error(capsys, ["render", str(fresh)], "has no checkpoints")
    assert not (fresh / "checkpoints").exists()  # looking did not create one


def test_checkpoint_that_does_not_fit_is_one_line(spread_run, tmp_path, capsys):
    path, _, _ = spread_run
    wider = shutil.copytree(path, tmp_path / "wider")  # same names, other shapes
    config = json.loads((wider / "config.json").read_text())
    (wider / "config.json").write_text(json.dumps({**config, "critic_hidden": [32]}))
    one_line_error(capsys, ["render", str(wider)], "does not match this run's config")
    deeper = shutil.copytree(path, tmp_path / "deeper")  # a layer the checkpoint lacks
    (deeper / "config.json").write_text(json.dumps({**config, "critic_hidden": [16, 16]}))
    one_line_error(capsys, ["render", str(deeper)], "does not match this run's config")
    broken = shutil.copytree(path, tmp_path / "broken")
    (broken / "checkpoints" / str(EPISODE) / "default" / "_METADATA").unlink()
    one_line_error(capsys, ["render", str(broken)], "is corrupt or does not match")


# DRAWINGS of hand-made episodes (numpy only)
def spread_episode():
    c = SpreadConfig(num_agents=3, num_landmarks=2)
    pos = np.array([[[0.0, 0.0], [0.08, 0.0], [0.9, 0.9]]] * 2)  # agents 0, 1 overlap
    neighbors = np.array([[[1, 0], [0, 1], [2, 2]]] * 2)
    mask = np.array([[[True, False], [True, False], [False, False]]] * 2)  # one link, both ways
    return render.Episode(
        env="spread",
        config=c,
        states={"agent_pos": pos, "landmark_pos": np.array([[[0.5, -0.5], [-0.5, 0.5]]] * 2)},
        neighbors=neighbors,
        neighbor_mask=mask,
        reward=np.array([-1.25]),
        steps={"kind": np.zeros((1, 3), int), "param": np.zeros((1, 3))},
    )


def test_spread_drawing_is_to_scale_with_graph_and_collisions():
    ep = spread_episode()
    canvas = render.canvas(ep)
    render.draw(canvas, ep, 1)
    circles = [p for p in canvas.map.patches if isinstance(p, Circle)]
    agents = [p for p in circles if p.get_radius() == ep.config.agent_size]
    assert len(agents) == 3
    assert sum(p.get_radius() == ep.config.landmark_size for p in circles) == 2
    assert [np.allclose(p.get_edgecolor()[:3], RED) for p in agents] == [True, True, False]
    links = [c for c in canvas.map.collections if isinstance(c, LineCollection)]
    segs = [s for c in links for s in c.get_segments() if np.allclose(s, [[0, 0], [0.08, 0]])]
    assert len(segs) == 1  # the mutual link drawn once
    assert "step 1/1 · episode reward -1.25" in canvas.fig.get_suptitle()
    assert canvas.map.get_xlim() == canvas.map.get_ylim()


def engagement_episode(mission=False):
    c = EngagementConfig(
        num_agents=3,
        num_targets=2,
        target_hp=(3, 2),
        demand=(1, 1),
        num_obstacles=1,
        map_size=20.0,
        mission=mission,
    )
    states = {
        "agent_pos": np.array([[[2.0, 2.0], [10.0, 10.0], [15.0, 3.0]]] * 2),
        "agent_speed": np.full((2, 3), 5.0),
        "agent_heading": np.array([[0.0, np.pi / 2, np.pi]] * 2),
        "agent_type": np.array([[0, 1, 2]] * 2),
        "target_pos": np.array([[[5.0, 2.5], [16.0, 16.0]]] * 2),
        "target_hp": np.array([[2, 0], [1, 0]]),
        "target_alive": np.array([[True, False]] * 2),
        "obstacle_pos": np.array([[[10.0, 4.0]]] * 2),
        "obstacle_radius": np.array([[1.5]] * 2),
        "assignment": np.array([[0, 0, 0]] * 2),
        "rally_left": np.array([3, 2]),
    }
    return render.Episode(
        env="engagement",
        config=c,
        states=states,
        neighbors=np.zeros((2, 3, 7), int),
        neighbor_mask=np.zeros((2, 3, 7), bool),
        reward=np.array([-4.0]),
        steps={
            "kind": np.array([[2, 0, 1]]),
            "param": np.array([[0.2, 1.0, 0.5]]),
            "fire_outcome": np.array([[HIT, NO_FIRE, NO_FIRE]]),
        },
        authorized=np.array([[True, True], [True, True], [True, False]]),
    )


def test_engagement_drawing_shows_fire_targets_and_legend():
    ep = engagement_episode(mission=True)
    canvas = render.canvas(ep)
    render.draw(canvas, ep, 0)
    rays = fire_rays(canvas)
    end = np.array([2.0, 2.0]) + 5.0 * np.array([np.cos(0.2), np.sin(0.2)])  # R_hit along θ + φ
    assert len(rays) == 1 and np.allclose(rays[0], [[2.0, 2.0], end])
    targets = [p for p in canvas.map.patches if isinstance(p, Circle) and p.get_radius() == 1.5]
    assert len(targets) == 3  # 2 targets + the obstacle of radius 1.5
    dead = [p for p in targets if tuple(p.center) == (16.0, 16.0)][0]
    assert dead.get_linestyle() == "--" and not dead.get_fill()
    texts = [t.get_text() for t in canvas.map.texts]
    assert "T0: 2" in texts and "T1: 0" in texts
    legend = [t.get_text() for t in canvas.side.get_legend().get_texts()]
    assert "T0: HP 2/3, agents 3/1" in legend and "T1: destroyed" in legend
    assert "type 2: may engage T0" in legend
    title = canvas.fig.get_suptitle()
    assert "step 0/1 · t = 0.00 s · targets alive 1/2 · rally (CPPC-GS)" in title
    side = " ".join(t.get_text() for t in canvas.side.texts)
    assert "hit: 1" in side and "miss: 0" in side
    render.draw(canvas, ep, 1)  # the final state: no action, so no rays
    assert fire_rays(canvas) == []


def fire_rays(canvas):
    red = [
        c
        for c in canvas.map.collections
        if isinstance(c, LineCollection) and np.allclose(c.get_colors()[0][:3], RED)
    ]
    return [s for c in red for s in c.get_segments()]


def platform_episode():
    c = PlatformConfig()
    enemies = np.array([[[230.0, 40.0], [730.0, 40.0]], [[201.5, 40.0], [730.0, 40.0]]] * 2)
    return render.Episode(
        env="platform",
        config=c,
        states={
            "player_pos": np.array([[0.0, 40.0], [114.7, 40.0], [1035.0, 40.0]]),
            "player_vel": np.zeros((3, 2)),
            "enemy_pos": enemies[:3],
            "enemy_dx": np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, -30.0]]),
            "t": np.arange(3),
        },
        neighbors=np.zeros((3, 1, 0), int),
        neighbor_mask=np.zeros((3, 1, 0), bool),
        reward=np.array([0.11, 0.89]),
        steps={"kind": np.array([[1], [0]]), "param": np.array([[300.0], [30.0]])},
    )


def test_platform_drawing_shows_the_boxes_to_scale_and_the_action():
    from matplotlib.patches import Rectangle

    ep = platform_episode()
    canvas = render.canvas(ep)
    render.draw(canvas, ep, 1)
    boxes = [p for p in canvas.map.patches if isinstance(p, Rectangle)]
    platforms = sorted((p.get_x(), p.get_width()) for p in boxes if p.get_height() == 40.0)
    assert platforms == [(0.0, 250.0), (475.0, 275.0), (985.0, 50.0)]
    red = [p for p in boxes if np.allclose(p.get_facecolor()[:3], RED)]
    assert sorted((p.get_x(), p.get_y()) for p in red) == [(201.5, 40.0), (730.0, 40.0)]
    player = [p for p in boxes if p.get_zorder() == 5]
    assert len(player) == 1 and (player[0].get_x(), player[0].get_width()) == (114.7, 20.0)
    assert any(np.allclose(line.get_xdata(), 1035.0) for line in canvas.map.lines)  # the goal
    side = " ".join(t.get_text() for t in canvas.side.texts)
    assert "action: run 30.0" in side and "range 0–30" in side  # a_1, taken in s_1
    assert "step 1/2 · episode reward 0.110" in canvas.fig.get_suptitle()
    render.draw(canvas, ep, 0)
    assert "action: hop 300.0" in " ".join(t.get_text() for t in canvas.side.texts)
    render.draw(canvas, ep, 2)
    assert "final state: goal reached" in " ".join(t.get_text() for t in canvas.side.texts)


def goal_episode(**overrides):
    states = {
        "player_pos": np.array([[0.0, -3.0], [6.0, 6.0]]),
        "player_orientation": np.array([0.0, np.pi / 2]),
        "keeper_pos": np.array([[15.0, 0.0], [14.0, 2.0]]),
        "keeper_orientation": np.array([np.pi, np.pi]),
        "ball_pos": np.array([[1.6, -3.0], [7.0, 7.0]]),
    }
    return render.Episode(
        env="goal",
        config=GoalConfig(**overrides),
        states=states,
        neighbors=np.zeros((2, 1, 0), int),
        neighbor_mask=np.zeros((2, 1, 0), bool),
        reward=np.array([0.0]),
        steps={"kind": np.array([[0]]), "param": np.array([[[8.0, -5.0, 0.0, 0.0]]])},
    )


@pytest.mark.parametrize("uses_y", [False, True])
def test_goal_drawing_to_scale_with_the_action_target(uses_y):
    ep = goal_episode(kick_to_uses_y=uses_y)
    canvas = render.canvas(ep)
    render.draw(canvas, ep, 0)
    radii = sorted(p.get_radius() for p in canvas.map.patches if isinstance(p, Circle))
    assert radii == [0.4, 0.9, 0.9, 1.6, 2.0]  # ball, keeper, player, kick reach, catch radius
    crosses = [ln for ln in canvas.map.lines if ln.get_marker() == "x"]
    target = [8.0, -5.0] if uses_y else [8.0, 8.0]  # the original kicks towards (x, x)
    assert len(crosses) == 1 and np.allclose(np.ravel(crosses[0].get_xydata()), target)
    side = " ".join(t.get_text() for t in canvas.side.texts)
    assert "kick-to x 8.00, y -5.00" in side
    assert ("only x" in side) != uses_y
    assert "action 0/1" in canvas.fig.get_suptitle()
    render.draw(canvas, ep, 1)  # the final state: no action, no target
    assert not [ln for ln in canvas.map.lines if ln.get_marker() == "x"]


def test_frame_indices_always_end_on_the_final_state():
    assert render.frame_indices(25, 1) == list(range(26))
    assert render.frame_indices(18, 4) == [0, 4, 8, 12, 16, 18]
    long = render.frame_indices(400, 4)
    assert long[-2:] == [396, 400] and len(long) == 101
    with pytest.raises(ValueError):
        render.frame_indices(10, 0)


def test_animation_of_a_hand_made_episode(tmp_path):
    ep = dataclasses.replace(engagement_episode(), label="hand-made")
    frames = render.save_animation(ep, tmp_path / "e.gif", every=1, fps=4, dpi=40)
    assert frames == [0, 1]
    with Image.open(tmp_path / "e.gif") as im:
        assert im.n_frames == 2 and im.size == (400, 272) and im.info["duration"] == 250


def test_library_code_and_benchmarks_import_nothing_from_commands():
    """Layering: commands/ are thin wrappers; what they share with benchmarks (restoring an agent,
    recording its rollout) lives below them, in pdgn_jax.driver.rollout."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    files = [
        p
        for folder in ("pdgn_jax", "envs_jax", "experiments", "benchmarks")
        for p in (root / folder).rglob("*.py")
        if "commands" not in p.parts and p.name != "cli.py"
    ]
    assert len(files) > 20
    offenders = []
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else []
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            offenders += [f"{path.name}: {n}" for n in names if n.startswith("pdgn_jax.commands")]
    assert offenders == []
