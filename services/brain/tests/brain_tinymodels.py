"""Tiny models built locally by the tests (no hub access): LeRobot ACT policies (mobile base, arm) and a
Qwen2-VL VLM."""

from __future__ import annotations

from pathlib import Path

import numpy as np

IMG_H, IMG_W = 48, 64
STATE_NAMES = ["front_min_m", "left_min_m", "right_min_m", "global_min_m"]


def tiny_lerobot_dataset(root: Path, episodes: int = 2, frames: int = 12):
    """A LeRobotDataset of image + scan-minima state -> 2-D twist (turn toward a bright stripe)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = {
        "observation.images.front": {"dtype": "image", "shape": (IMG_H, IMG_W, 3),
                                     "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (len(STATE_NAMES),), "names": STATE_NAMES},
        "action": {"dtype": "float32", "shape": (2,), "names": ["linear_x", "angular_z"]},
    }
    ds = LeRobotDataset.create("cerebra/tiny", fps=10, features=features, root=root, robot_type="tb3",
                               use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        for _ in range(frames):
            img = np.full((IMG_H, IMG_W, 3), 90, np.uint8)
            col = int(rng.integers(4, IMG_W - 4))
            img[:, col - 3:col + 3] = 250
            ang = float((IMG_W / 2 - col) / (IMG_W / 2))
            ds.add_frame({"observation.images.front": img,
                          "observation.state": rng.uniform(0.3, 3.0, len(STATE_NAMES)).astype(np.float32),
                          "action": np.array([0.15, ang], np.float32), "task": "go to the white cylinder"})
        ds.save_episode()
    ds.finalize()
    return ds


def tiny_act_policy(out: Path, work: Path, steps: int = 3) -> Path:
    """Train a tiny ACT for a few steps on tiny_lerobot_dataset and save policy + processors to `out`."""
    root = work / "dataset"
    return _train_tiny_act(tiny_lerobot_dataset(root), "cerebra/tiny", root, out, steps, fps=10)


ARM_IMG = (24, 32)   # (height, width) of the tiny arm dataset's camera images


def tiny_arm_dataset(root: Path, cameras: tuple[str, ...] = ("camera1", "camera2"), action_dim: int = 7,
                     episodes: int = 2, frames: int = 10):
    """A LeRobotDataset shaped like the LeRobot robosuite ones: observation.images.camera1/2, a 9-D
    observation.state, a 7-D (or `action_dim`) action; random content, 20 fps."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from cerebra.common.arm import ARM

    h, w = ARM_IMG
    features: dict[str, dict] = {f"observation.images.{c}": {"dtype": "image", "shape": (h, w, 3),
                                                            "names": ["height", "width", "channels"]}
                                 for c in cameras}
    features["observation.state"] = {"dtype": "float32", "shape": (len(ARM.state_names),),
                                     "names": list(ARM.state_names)}
    features["action"] = {"dtype": "float32", "shape": (action_dim,), "names": list(ARM.action_names[:action_dim])}
    ds = LeRobotDataset.create("cerebra/tiny-arm", fps=20, features=features, root=root, robot_type="panda",
                               use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(episodes):
        for _ in range(frames):
            frame: dict = {f"observation.images.{c}": rng.integers(0, 255, (h, w, 3), dtype=np.uint8) for c in cameras}
            frame["observation.state"] = rng.uniform(-1, 1, len(ARM.state_names)).astype(np.float32)
            frame["action"] = rng.uniform(-1, 1, action_dim).astype(np.float32)
            frame["task"] = "lift the red cube"
            ds.add_frame(frame)
        ds.save_episode()
    ds.finalize()
    return ds


def tiny_arm_act_policy(out: Path, work: Path, action_dim: int = 7, steps: int = 2) -> Path:
    """A tiny arm ACT (two cameras, 9-D state, `action_dim` action) saved with its processors to `out`."""
    root = work / f"arm-dataset-{action_dim}"
    return _train_tiny_act(tiny_arm_dataset(root, action_dim=action_dim), "cerebra/tiny-arm", root, out, steps, fps=20)


def _train_tiny_act(meta_ds, repo_id: str, root: Path, out: Path, steps: int, fps: int) -> Path:
    import torch
    from lerobot.configs.types import FeatureType
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.utils.feature_utils import dataset_to_policy_features

    feats = dataset_to_policy_features(meta_ds.meta.features)
    outputs = {k: f for k, f in feats.items() if f.type is FeatureType.ACTION}
    inputs = {k: f for k, f in feats.items() if k not in outputs}
    chunk = 5
    cfg = ACTConfig(input_features=inputs, output_features=outputs, chunk_size=chunk, n_action_steps=chunk,
                    dim_model=32, n_heads=2, dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1,
                    latent_dim=8, use_vae=False, pretrained_backbone_weights=None, device="cpu")
    policy = ACTPolicy(cfg)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta_ds.meta.stats)
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps={"action": [i / fps for i in range(chunk)]})
    loader = torch.utils.data.DataLoader(ds, batch_size=8, shuffle=True)
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-3)
    policy.train()
    it = iter(loader)
    for _ in range(steps):
        try:
            batch = next(it)
        except StopIteration:
            it = iter(loader)
            batch = next(it)
        loss, _ = policy.forward(pre(batch))
        opt.zero_grad()
        loss.backward()
        opt.step()
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out


ANSWER = '{"linear_x": 0.1, "angular_z": -0.2}'
CHAT_TEMPLATE = (
    "{% for message in messages %}<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}{% else %}"
    "{% for c in message['content'] %}{% if c['type'] == 'image' %}<|vision_start|><|image_pad|><|vision_end|>"
    "{% elif c['type'] == 'text' %}{{ c['text'] }}{% endif %}{% endfor %}{% endif %}<|im_end|>\n"
    "{% endfor %}{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}"
)


def tiny_qwen2_vl(out: Path, answers_json: bool = False) -> Path:
    """A tiny random Qwen2-VL (config + word-level tokenizer + processor) saved to `out`.

    With `answers_json` the final norm is zeroed, so every logit is 0 and greedy decoding
    always picks token 0, which is a whole JSON action: the model "answers" deterministically.
    """
    import torch
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import (
        PreTrainedTokenizerFast,
        Qwen2VLConfig,
        Qwen2VLForConditionalGeneration,
        Qwen2VLImageProcessor,
        Qwen2VLProcessor,
        Qwen2VLVideoProcessor,
    )

    specials = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
                "<|image_pad|>", "<|video_pad|>", "<unk>"]
    words = ("go to the white cylinder stop left right back instruction lidar summary json object reply with only "
             "drive turn robot image front min m . , : { } \" 0 1 2 3 4 5 6 7 8 9 linear_x angular_z").split()
    vocab = {ANSWER: 0}
    for tok in [*specials, *words]:
        vocab.setdefault(tok, len(vocab))
    tk = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    tk.pre_tokenizer = pre_tokenizers.WhitespaceSplit()
    tokenizer = PreTrainedTokenizerFast(tokenizer_object=tk, unk_token="<unk>", eos_token="<|im_end|>",
                                        pad_token="<|endoftext|>", additional_special_tokens=specials[:7],
                                        model_input_names=["input_ids", "attention_mask"])
    ids = {t: vocab[t] for t in specials}
    config = Qwen2VLConfig(
        text_config={"vocab_size": len(vocab), "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1,
                     "num_attention_heads": 2, "num_key_value_heads": 1, "max_position_embeddings": 512,
                     "rope_parameters": {"rope_type": "default", "rope_theta": 10000.0, "mrope_section": [2, 3, 3]},
                     "bos_token_id": None, "eos_token_id": ids["<|im_end|>"], "pad_token_id": ids["<|endoftext|>"]},
        vision_config={"depth": 1, "embed_dim": 16, "hidden_size": 32, "num_heads": 2, "mlp_ratio": 2,
                       "patch_size": 14, "spatial_merge_size": 2, "temporal_patch_size": 2},
        image_token_id=ids["<|image_pad|>"], video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"], vision_end_token_id=ids["<|vision_end|>"],
        bos_token_id=None, eos_token_id=ids["<|im_end|>"], pad_token_id=ids["<|endoftext|>"])
    torch.manual_seed(0)
    model = Qwen2VLForConditionalGeneration(config)
    if answers_json:
        for name, p in model.named_parameters():
            if name.endswith("language_model.norm.weight"):
                p.data.zero_()
    model.generation_config.bos_token_id = None
    model.generation_config.eos_token_id = ids["<|im_end|>"]
    model.generation_config.pad_token_id = ids["<|endoftext|>"]
    size = {"shortest_edge": 56 * 56, "longest_edge": 112 * 112}
    processor = Qwen2VLProcessor(image_processor=Qwen2VLImageProcessor(size=size),
                                 tokenizer=tokenizer, video_processor=Qwen2VLVideoProcessor(size=size),
                                 chat_template=CHAT_TEMPLATE)
    model.save_pretrained(out)
    processor.save_pretrained(out)
    return out


def tiny_smolvlm(out: Path) -> Path:
    """A tiny SmolVLM config + word-level tokenizer + processor (no weights: SmolVLA builds it with
    load_vlm_weights=False) saved to `out`, for SmolVLA's `vlm_model_name`."""
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import (
        PreTrainedTokenizerFast,
        SmolVLMConfig,
        SmolVLMImageProcessor,
        SmolVLMProcessor,
        SmolVLMVideoProcessor,
    )

    specials = {"fake_image_token": "<fake_token_around_image>", "image_token": "<image>",
                "global_image_token": "<global-img>", "end_of_utterance_token": "<end_of_utterance>"}
    vocab: dict[str, int] = {}
    for t in ["<|endoftext|>", "<unk>", *specials.values(), *"lift the red cube stack pick place can".split()]:
        vocab.setdefault(t, len(vocab))
    for r in range(1, 7):
        for c in range(1, 7):
            vocab.setdefault(f"<row_{r}_col_{c}>", len(vocab))
    tk = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    tk.pre_tokenizer = pre_tokenizers.WhitespaceSplit()
    tok = PreTrainedTokenizerFast(tokenizer_object=tk, unk_token="<unk>", pad_token="<|endoftext|>",
                                  eos_token="<end_of_utterance>", extra_special_tokens=specials,
                                  model_input_names=["input_ids", "attention_mask"])
    SmolVLMConfig(
        text_config={"model_type": "llama", "vocab_size": len(vocab), "hidden_size": 64, "intermediate_size": 128,
                     "num_hidden_layers": 2, "num_attention_heads": 4, "num_key_value_heads": 2, "head_dim": 16,
                     "max_position_embeddings": 512, "pad_token_id": 0},
        vision_config={"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
                       "image_size": 64, "patch_size": 16},
        scale_factor=2, image_token_id=vocab["<image>"], pad_token_id=0).save_pretrained(out)
    images = SmolVLMImageProcessor(do_image_splitting=False, size={"longest_edge": 64},
                                   max_image_size={"longest_edge": 64})
    SmolVLMProcessor(image_processor=images, tokenizer=tok, video_processor=SmolVLMVideoProcessor(),
                     image_seq_len=4).save_pretrained(out)
    tok.save_pretrained(out)
    return out


def tiny_arm_smolvla(out: Path, work: Path) -> Path:
    """An untrained tiny SmolVLA for the arm with ONE camera (camera1) and one empty camera, saved with
    its processors to `out` (its tokenizer is the tiny SmolVLM's)."""
    from lerobot.configs.types import FeatureType
    from lerobot.policies.factory import make_pre_post_processors
    from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig
    from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy
    from lerobot.utils.feature_utils import dataset_to_policy_features

    vlm = tiny_smolvlm(work / "smolvlm")
    ds = tiny_arm_dataset(work / "smolvla-dataset", cameras=("camera1",))
    feats = dataset_to_policy_features(ds.meta.features)
    outputs = {k: f for k, f in feats.items() if f.type is FeatureType.ACTION}
    inputs = {k: f for k, f in feats.items() if k not in outputs}
    cfg = SmolVLAConfig(input_features=inputs, output_features=outputs, vlm_model_name=str(vlm),
                        load_vlm_weights=False, chunk_size=5, n_action_steps=5, num_vlm_layers=2,
                        resize_imgs_with_padding=(64, 64), empty_cameras=1, num_steps=2, device="cpu")
    policy = SmolVLAPolicy(cfg)
    pre, post = make_pre_post_processors(cfg, dataset_stats=ds.meta.stats)
    policy.save_pretrained(out)
    pre.save_pretrained(out)
    post.save_pretrained(out)
    return out
