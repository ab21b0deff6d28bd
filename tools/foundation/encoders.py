"""Image-text encoders (CLIP) behind one small interface: unit-norm embeddings and a logit scale."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np


class ImageTextEncoder(Protocol):
    """What the CLIP classifiers need from a model."""

    name: str
    logit_scale: float

    def encode_images(self, images: Sequence[np.ndarray]) -> np.ndarray:
        """Unit-norm embeddings (N x D) of H x W x 3 uint8 RGB images."""
        ...

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        """Unit-norm embeddings (N x D) of texts."""
        ...


def _unit(x: Any) -> np.ndarray:
    a = x.detach().float().cpu().numpy() if hasattr(x, "detach") else np.asarray(x, dtype=np.float32)
    return a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)


def _embeds(out: Any) -> Any:
    """transformers returns a tensor (4.x) or an output whose pooler_output is the projection (5.x)."""
    return out if hasattr(out, "detach") else out.pooler_output


class HFClipEncoder:
    """A transformers CLIP checkpoint (CLIPModel + its processor) from a local directory."""

    def __init__(self, path: Path, device: str = "cpu") -> None:
        import torch
        from transformers import AutoProcessor, CLIPModel

        self._torch = torch
        self.processor = AutoProcessor.from_pretrained(path)
        self.model = CLIPModel.from_pretrained(path).eval().to(device)
        self.device = device
        self.name = f"transformers-clip:{path}"
        self.logit_scale = float(self.model.logit_scale.detach().exp())

    def encode_images(self, images: Sequence[np.ndarray]) -> np.ndarray:
        inputs = self.processor(images=list(images), return_tensors="pt")
        with self._torch.inference_mode():
            return _unit(_embeds(self.model.get_image_features(pixel_values=inputs["pixel_values"].to(self.device))))

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        inputs = self.processor(text=list(texts), return_tensors="pt", padding=True)
        with self._torch.inference_mode():
            out = self.model.get_text_features(input_ids=inputs["input_ids"].to(self.device),
                                               attention_mask=inputs["attention_mask"].to(self.device))
        return _unit(_embeds(out))


class OpenClipEncoder:
    """An open_clip checkpoint directory (`open_clip_config.json` + weights), loaded with `local-dir:`."""

    def __init__(self, path: Path, device: str = "cpu") -> None:
        try:
            import open_clip
        except ImportError as exc:
            raise ImportError("the openclip backends need open_clip_torch and a torchvision that matches torch: "
                              "pip install -e '.[clip]' (see the README's optional extras)") from exc
        import torch
        from PIL import Image

        self._torch, self._image = torch, Image
        self.model, self.preprocess = open_clip.create_model_from_pretrained(f"local-dir:{path}")
        self.model = self.model.eval().to(device)
        self.tokenizer = open_clip.get_tokenizer(f"local-dir:{path}")
        self.device = device
        self.name = f"open_clip:{path}"
        self.logit_scale = float(self.model.logit_scale.detach().exp())

    def encode_images(self, images: Sequence[np.ndarray]) -> np.ndarray:
        x = self._torch.stack([self.preprocess(self._image.fromarray(im)) for im in images]).to(self.device)
        with self._torch.inference_mode():
            return _unit(self.model.encode_image(x, normalize=True))

    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        with self._torch.inference_mode():
            return _unit(self.model.encode_text(self.tokenizer(list(texts)).to(self.device), normalize=True))
