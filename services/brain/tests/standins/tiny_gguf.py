"""A tiny random llama-architecture GGUF model (a few hundred kB), built locally with the `gguf`
package, for a real llama.cpp server (llama-cpp-python) in the opt-in `llamacpp` tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np

EMBED, FF, HEADS, VOCAB_PIECES = 64, 128, 4, ["{", "}", '"', ":", ",", " ", "0", ".", "1", "2", "-",
                                              "linear_x", "angular_z", '{"linear_x": 0.1, "angular_z": -0.2}']
CHATML = ("{% for m in messages %}<|im_start|>{{ m['role'] }}\n{{ m['content'] }}<|im_end|>\n{% endfor %}"
          "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")


def _vocab() -> tuple[list[str], list[float], list[int]]:
    """SentencePiece-style: unk, bos, eos, 256 byte tokens (any text can be spelled), a few pieces."""
    tokens = ["<unk>", "<s>", "</s>"] + [f"<0x{i:02X}>" for i in range(256)] + VOCAB_PIECES
    types = [2, 3, 3] + [6] * 256 + [1] * len(VOCAB_PIECES)   # unknown, control, byte, normal
    scores = [0.0] * len(tokens)
    return tokens, scores, types


def tiny_gguf(path: Path, seed: int = 0) -> Path:
    import gguf

    rng = np.random.default_rng(seed)
    tokens, scores, types = _vocab()
    vocab = len(tokens)

    def weight(*shape: int) -> np.ndarray:
        return (rng.standard_normal(shape) * 0.2).astype(np.float32)

    w = gguf.GGUFWriter(str(path), "llama")
    w.add_context_length(16384)
    w.add_embedding_length(EMBED)
    w.add_block_count(1)
    w.add_feed_forward_length(FF)
    w.add_head_count(HEADS)
    w.add_head_count_kv(HEADS)
    w.add_rope_dimension_count(EMBED // HEADS)
    w.add_layer_norm_rms_eps(1e-5)
    w.add_file_type(gguf.LlamaFileType.ALL_F32)
    w.add_tokenizer_model("llama")
    w.add_token_list(tokens)
    w.add_token_scores(scores)
    w.add_token_types(types)
    w.add_bos_token_id(1)
    w.add_eos_token_id(2)
    w.add_unk_token_id(0)
    w.add_chat_template(CHATML)
    w.add_tensor("token_embd.weight", weight(vocab, EMBED))
    w.add_tensor("blk.0.attn_norm.weight", np.ones(EMBED, np.float32))
    for name in ("attn_q", "attn_k", "attn_v", "attn_output"):
        w.add_tensor(f"blk.0.{name}.weight", weight(EMBED, EMBED))
    w.add_tensor("blk.0.ffn_norm.weight", np.ones(EMBED, np.float32))
    w.add_tensor("blk.0.ffn_gate.weight", weight(FF, EMBED))
    w.add_tensor("blk.0.ffn_up.weight", weight(FF, EMBED))
    w.add_tensor("blk.0.ffn_down.weight", weight(EMBED, FF))
    w.add_tensor("output_norm.weight", np.ones(EMBED, np.float32))
    w.add_tensor("output.weight", weight(vocab, EMBED))
    w.write_header_to_file()
    w.write_kv_data_to_file()
    w.write_tensors_to_file()
    w.close()
    return path
