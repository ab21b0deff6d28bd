"""Tiny random-init checkpoints of the foundation models, built from configs (no hub needed).

They have the layout of real checkpoint directories, so the loading and inference code of the
foundation backends is exercised end to end; their outputs are meaningless.
"""

from __future__ import annotations

import json
import string
from pathlib import Path
from typing import Any

#: Words the tiny tokenizers know whole; any other text falls back to single letters.
_WORDS = ("a", "photo", "of", "car", "the", "suv", "sedan", "red", "blue", "green", "white", "black",
          "silver", "grey", "gray", "yellow", "orange")


def _clip_vocab() -> dict[str, int]:
    vocab: dict[str, int] = {}
    for ch in string.ascii_lowercase + string.digits + ".,'-":
        vocab.setdefault(ch, len(vocab))
        vocab.setdefault(ch + "</w>", len(vocab))
    return vocab


def _clip_merges() -> list[str]:
    """BPE merges that build each known word letter by letter (the last merge adds `</w>`)."""
    merges: list[str] = []
    for word in _WORDS:
        if len(word) < 2:
            continue
        pieces = list(word[:-1]) + [word[-1] + "</w>"]
        while len(pieces) > 1:
            merges.append(f"{pieces[0]} {pieces[1]}")
            pieces = [pieces[0] + pieces[1]] + pieces[2:]
    return list(dict.fromkeys(merges))


def save_clip_tokenizer(out: Path) -> None:
    """A CLIP BPE tokenizer with a few dozen tokens: vocab.json, merges.txt and its config."""
    from transformers import CLIPTokenizer

    out.mkdir(parents=True, exist_ok=True)
    vocab = _clip_vocab()
    merges = _clip_merges()
    for m in merges:  # every merge result must be a token
        vocab.setdefault(m.replace(" ", ""), len(vocab))
    # the special tokens come last, as in CLIP (OWL-ViT treats a query starting with id 0 as padding)
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    (out / "vocab.json").write_text(json.dumps(vocab))
    (out / "merges.txt").write_text("#version: 0.2\n" + "\n".join(merges) + "\n")
    tok = CLIPTokenizer(str(out / "vocab.json"), str(out / "merges.txt"), unk_token="<|endoftext|>",
                        pad_token="<|endoftext|>")
    tok.save_pretrained(out)


def _clip_text(tok: "Any") -> dict[str, int]:
    return {"vocab_size": len(tok), "hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1,
            "num_attention_heads": 2, "max_position_embeddings": 16, "bos_token_id": tok.bos_token_id,
            "eos_token_id": tok.eos_token_id, "pad_token_id": tok.pad_token_id}


def _clip_vision(image_size: int) -> dict[str, int]:
    return {"hidden_size": 32, "intermediate_size": 64, "num_hidden_layers": 1, "num_attention_heads": 2,
            "image_size": image_size, "patch_size": 16}


def save_tiny_clip(out: Path, seed: int = 0) -> Path:
    """A random-init transformers CLIP (32-wide, one layer, 64 px) with processor, in `out`."""
    import torch
    from transformers import CLIPConfig, CLIPImageProcessor, CLIPModel, CLIPProcessor, CLIPTokenizer

    save_clip_tokenizer(out)
    tok = CLIPTokenizer.from_pretrained(out)
    torch.manual_seed(seed)
    model = CLIPModel(CLIPConfig(text_config=_clip_text(tok), vision_config=_clip_vision(64),
                                 projection_dim=16)).eval()
    model.save_pretrained(out)
    images = CLIPImageProcessor(size={"shortest_edge": 64}, crop_size={"height": 64, "width": 64})
    CLIPProcessor(image_processor=images, tokenizer=tok).save_pretrained(out)
    return out


def save_tiny_owlvit(out: Path, seed: int = 0) -> Path:
    """A random-init OWL-ViT detector (32-wide, one layer, 64 px, 16 box queries) with processor."""
    import torch
    from transformers import CLIPTokenizer, OwlViTConfig, OwlViTForObjectDetection, OwlViTImageProcessor, OwlViTProcessor

    save_clip_tokenizer(out)
    tok = CLIPTokenizer.from_pretrained(out)
    torch.manual_seed(seed)
    model = OwlViTForObjectDetection(OwlViTConfig(text_config=_clip_text(tok), vision_config=_clip_vision(64),
                                                  projection_dim=32)).eval()
    with torch.no_grad():  # small heads: boxes near the patch grid, scores near 0.5 (not saturated)
        for head in (model.box_head, model.class_head):
            for m in head.modules():
                if isinstance(m, torch.nn.Linear):
                    m.weight.normal_(0.0, 0.02)
                    m.bias.zero_()
    model.save_pretrained(out)
    images = OwlViTImageProcessor(size={"height": 64, "width": 64}, crop_size={"height": 64, "width": 64})
    OwlViTProcessor(image_processor=images, tokenizer=tok).save_pretrained(out)
    return out


def save_tiny_sam(out: Path, seed: int = 0) -> Path:
    """A random-init SAM (tiny ViT image encoder at 64 px, full prompt encoder and mask decoder)."""
    import torch
    from transformers import SamConfig, SamImageProcessor, SamModel, SamProcessor

    out.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(seed)
    vision = {"hidden_size": 32, "output_channels": 16, "num_hidden_layers": 1, "num_attention_heads": 2,
              "image_size": 64, "patch_size": 16, "mlp_dim": 64, "global_attn_indexes": [0],
              "window_size": 2, "num_pos_feats": 8}
    prompt = {"hidden_size": 16, "image_size": 64, "patch_size": 16, "mask_input_channels": 4}
    decoder = {"hidden_size": 16, "num_hidden_layers": 1, "num_attention_heads": 2, "mlp_dim": 32,
               "iou_head_hidden_dim": 16}
    model = SamModel(SamConfig(vision_config=vision, prompt_encoder_config=prompt, mask_decoder_config=decoder)).eval()
    model.save_pretrained(out)
    images = SamImageProcessor(size={"longest_edge": 64}, pad_size={"height": 64, "width": 64},
                               mask_size={"longest_edge": 16}, mask_pad_size={"height": 16, "width": 16})
    SamProcessor(image_processor=images).save_pretrained(out)
    return out


def save_tiny_openclip(out: Path, seed: int = 0) -> Path:
    """A random-init open_clip ViT (32-wide, one layer, 64 px) saved as a `local-dir:` checkpoint."""
    import open_clip
    import torch
    from open_clip.push_to_hf_hub import save_for_hf

    cfg = {"embed_dim": 32,
           "vision_cfg": {"image_size": 64, "layers": 1, "width": 32, "head_width": 16, "patch_size": 16},
           "text_cfg": {"context_length": 77, "vocab_size": 49408, "width": 32, "heads": 2, "layers": 1}}
    torch.manual_seed(seed)
    model = open_clip.create_model("ViT-B-32", **cfg).eval()  # overrides replace the whole architecture
    out.mkdir(parents=True, exist_ok=True)
    save_for_hf(model, open_clip.SimpleTokenizer(context_length=77), cfg, str(out), safe_serialization=True)
    return out
