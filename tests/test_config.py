"""TrainConfig.validate, resolve and from_json refuse what makes no sense, in one line naming the
field (no JAX compile: resolve only builds the env's config)."""

import json

import pytest

from envs_jax.core import ConfigError
from pdgn_jax.cli import main
from pdgn_jax.config import TrainConfig, parse_sets, resolve
from pdgn_jax.driver.runner import load_run_config


def smoke(**sets) -> TrainConfig:
    return resolve("spread", "pdgn", "smoke", sets)


@pytest.mark.parametrize(
    "setting, needle",
    [
        ("lr_critic=nan", "lr_critic=nan must be a finite number"),
        ("lr_critic=NaN", "lr_critic=nan must be a finite number"),
        ("lr_actor=inf", "lr_actor=inf must be a finite number"),
        ("tau=-Infinity", "tau=-inf must be a finite number"),
        ("lr_critic=0", "lr_critic=0.0 must be > 0.0"),
        ("lr_actor=-1e-3", "lr_actor=-0.001 must be > 0.0"),
        ("lr_kappa=0", "lr_kappa=0.0 must be > 0.0"),
        ("lr_critic_power=-0.6", "lr_critic_power=-0.6 must be >= 0.0"),
        ("eps_start=1.5", "eps_start=1.5 must be >= 0.0 and <= 1.0"),
        ("eps_end=-0.1", "eps_end=-0.1 must be >= 0.0 and <= 1.0"),
        ("eps_decay=-1e-4", "eps_decay=-0.0001 must be >= 0.0"),
        ("max_grad_norm=-1", "max_grad_norm=-1.0 must be >= 0.0"),
        ("trr_lambda=-0.03", "trr_lambda=-0.03 must be >= 0.0"),
        ("mean_reg=-1e-3", "mean_reg=-0.001 must be >= 0.0"),
        ("log_std_min=2", "log_std_min=2.0 must be < log_std_max=2.0"),
        ("gamma=1", "gamma=1.0: need 0 < gamma < 1"),
        ("tau=0", "tau=0.0 must be > 0.0 and <= 1.0"),
        ("encoder_out=0", "encoder_out=0 must be >= 1"),
        ("replay_min_run=0", "replay_min_run=0 must be >= 1"),
        ("policy_hidden=16,0", "policy_hidden=(16, 0): every layer width must be >= 1"),
        ("dqn_bins=1", "dqn_bins=1 must be >= 2"),
        ("warmup_episodes=-1", "warmup_episodes=-1 must be >= 0"),
        ("explore_guide_share=1.5", "explore_guide_share=1.5 must be >= 0.0 and <= 1.0"),
        ("explore_guide=pdqn", "explore_guide='pdqn'; valid: a controller, os-scripted, still"),
        (
            "explore_guide=os-scripted",
            "explore_guide=os-scripted needs env engagement, not 'spread'",
        ),
    ],
)
def test_nonsense_settings_are_refused(setting, needle):
    train, _ = parse_sets([setting])
    with pytest.raises(ConfigError) as err:
        smoke(**train)
    assert needle in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("value", ["128", "128,", "[128]", "128, "])
def test_a_one_element_tuple_is_given_as_a_number_with_or_without_a_comma_or_a_list(value):
    train, _ = parse_sets([f"policy_hidden={value}"])
    assert smoke(**train).policy_hidden == (128,)


def test_longer_tuples_as_before():
    for value in ("128,64", "128,64,", "[128,64]"):
        assert smoke(**parse_sets([f"policy_hidden={value}"])[0]).policy_hidden == (128, 64)


def test_a_tuple_field_still_refuses_a_word_and_an_env_tuple_takes_one_number():
    with pytest.raises(ConfigError, match="policy_hidden='wide' has type str, expected tuple"):
        smoke(**parse_sets(["policy_hidden=wide"])[0])
    assert resolve(
        "engagement", "pdgn", "smoke", env_overrides={"num_targets": 1, "target_hp": 7, "demand": 2}
    ).env_overrides


def test_edge_values_are_accepted():
    c = smoke(eps_start=1.0, eps_end=0.0, eps_decay=0.0, max_grad_norm=0.0, trr_lambda=0.0)
    assert (c.eps_end, c.max_grad_norm, c.trr_lambda) == (0.0, 0.0, 0.0)
    assert smoke(lr_actor_power=0.0, tau=1.0, n_conv=0).tau == 1.0


def test_only_the_parametrised_agents_follow_a_guide():
    with pytest.raises(ConfigError, match="explore_guide is for pdgn, pdgn-r, pdqn .*, not dqn"):
        resolve("spread", "dqn", "smoke", {"explore_guide": "nearest-landmark"})
    assert resolve("engagement", "pdqn", "smoke", {"explore_guide": "os-scripted"}).explore_guide


def test_os_scripted_needs_engagement_before_a_run_dir_exists(tmp_path, capsys):
    with pytest.raises(ConfigError, match="algo os-scripted needs env engagement, not 'spread'"):
        resolve("spread", "os-scripted", "smoke")
    assert resolve("engagement", "os-scripted", "smoke").algo == "os-scripted"
    out = tmp_path / "run"
    argv = ["train", "--algo", "os-scripted", "--env", "spread", "--preset", "smoke"]
    assert main([*argv, "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err == "pdgn: error: algo os-scripted needs env engagement, not 'spread'\n"
    assert not out.exists()


def test_from_json_round_trips_and_refuses_unknown_keys():
    config = smoke(lr_critic=3e-3)
    assert TrainConfig.from_json(json.loads(json.dumps(config.to_json()))) == config
    with pytest.raises(ConfigError, match=r"config.json has unknown setting\(s\) bogus, lr\b"):
        TrainConfig.from_json({**config.to_json(), "lr": 1e-3, "bogus": 1})


def test_run_config_with_unknown_keys_is_an_error_but_seeds_are_not(tmp_path, capsys):
    payload = {**smoke().to_json(), "seeds": [0, 1]}
    (tmp_path / "config.json").write_text(json.dumps(payload))
    assert load_run_config(tmp_path) == (smoke(), [0, 1])  # load_run_config pops "seeds"
    (tmp_path / "config.json").write_text(json.dumps({**payload, "learning_rate": 1e-3}))
    assert main(["train", "--resume", str(tmp_path), "--no-progress"]) == 2
    assert "unknown setting(s) learning_rate" in capsys.readouterr().err


@pytest.mark.parametrize("algo", ["pdgn", "pdqn", "dqn"])
def test_spread_paper_preset_is_table_4_whatever_the_tuned_one_does(algo):
    """Table 4 (shared/paper/tables.json, "table4_spread_params") as the paper preset resolves
    it for each algorithm of Table 5: the tuned preset's changes never leak into it."""
    c = resolve("spread", algo, "paper")
    assert (c.episodes, c.epoch, c.batch_size, c.buffer_size) == (5000, 5, 512, 100_000)
    assert (c.lr_critic, c.lr_actor, c.gamma, c.tau, c.trr_lambda) == (1e-2, 1e-3, 0.9, 0.01, 0.03)
    assert (c.eps_start, c.eps_decay, c.eps_end, c.warmup_episodes) == (1.0, 2e-4, 0.1, 800)
    assert (c.n_heads, c.encoder_hidden, c.encoder_out, c.conv_hidden) == (8, (32,), 64, 64)
    assert (c.policy_hidden, c.critic_hidden) == ((1024, 256), (256, 128, 256))
    assert not c.multipass and c.lr_schedule == "robbins_monro" and c.env_overrides == ()


@pytest.mark.parametrize("env", ["platform", "goal"])
def test_pamdp_tuned_preset_changes_only_the_widths_of_the_paper_learners(env):
    """The tuned preset is the paper preset with Bester's widths on pdgn / pdgn-r / pdqn (the
    learner ladder's pdgn-small rung, experiments/platform_ladder.py) and the mean penalty (the
    Goal ladder's pdgn-wide-mean-reg); everything else of theirs and of the paper's stays, and
    Bester's agents are untouched."""
    widths = ("critic_hidden", "encoder_hidden", "encoder_out", "policy_hidden")
    for algo in ("pdgn", "pdgn-r", "pdqn", "bester-mpdqn"):
        paper, tuned = resolve(env, algo, "paper"), resolve(env, algo, "tuned")
        changed = {
            k for k in paper.to_json() if getattr(paper, k) != getattr(tuned, k) and k != "preset"
        }
        recipe = {*widths, "mean_reg"}
        assert changed == (set() if algo == "bester-mpdqn" else recipe), (algo, changed)
    tuned = resolve(env, "pdgn", "tuned")
    assert tuned.mean_reg == 1e-3 and resolve(env, "pdgn", "paper").mean_reg == 0.0
    bester = resolve(env, "bester-mpdqn", "paper")
    assert tuned.critic_hidden == bester.critic_hidden and tuned.policy_hidden == ()
    assert tuned.encoder_out == bester.policy_hidden[0] and tuned.encoder_hidden == ()
    if env == "platform":
        from experiments.platform_ladder import RUNGS

        rung = resolve(env, "pdgn", "ladder", dict(RUNGS["pdgn-small"]["set"]))
        assert all(getattr(rung, k) == getattr(tuned, k) for k in widths)
    else:
        from experiments.goal_ladder import RUNGS

        rung = resolve(env, "pdgn", "quick", dict(RUNGS["pdgn-wide-mean-reg"]["set"]))
        assert all(getattr(rung, k) == getattr(tuned, k) for k in (*widths, "mean_reg"))
