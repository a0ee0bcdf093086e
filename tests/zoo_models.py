"""Tiny random-weight models of the zoo's checkpoints, written by ``save_pretrained`` into a folder: what the
zoo tests load instead of the hub's weights (offline, seconds). ``conftest.py`` serves each folder as a
session fixture (``sam_dir``, ``dino_dir``, ``owl_dir``, ``clipseg_dir``, ``florence2_dir``)."""

from __future__ import annotations

import json
import string
from pathlib import Path

import torch
import transformers
from tokenizers.pre_tokenizers import ByteLevel

WORDS = ("the", "a", "red", "blue", "green", "small", "apple", "mug", "cube", "bottle", "left", "of")
TINY = {"num_hidden_layers": 1, "num_attention_heads": 1}


def _bert_vocab() -> dict[str, int]:
    """bert-base-uncased's ids for the tokens Grounding DINO treats as special ([CLS] 101, [SEP] 102,
    "." 1012, "?" 1029), so its phrase masks work as with the real tokenizer; the query words after them."""
    tokens = {i: f"[unused{i}]" for i in range(1040)} | {0: "[PAD]", 100: "[UNK]", 101: "[CLS]", 102: "[SEP]"}
    tokens |= {103: "[MASK]", 1012: ".", 1029: "?"}
    return {token: i for i, token in tokens.items()} | {w: 1040 + i for i, w in enumerate(WORDS)}


def _clip_vocab() -> tuple[dict[str, int], list[tuple[str, str]]]:
    """A byte-pair vocabulary: every letter (so any text tokenizes), and merges that make each query word one
    token. Id 0 is an ordinary token: OWLv2 takes a text whose first id is 0 for a padding query."""
    vocab = {"!": 0, "<|startoftext|>": 1, "<|endoftext|>": 2}
    for letter in string.ascii_lowercase:
        vocab.setdefault(letter, len(vocab))
        vocab.setdefault(letter + "</w>", len(vocab))
    merges = []
    for word in WORDS:
        for k in range(2, len(word) + 1):
            pair = (word[: k - 1], word[k - 1] + ("</w>" if k == len(word) else ""))
            if pair not in merges:
                merges.append(pair)
                vocab.setdefault("".join(pair), len(vocab))
    return vocab, merges


def _save(folder: Path, model, processor) -> str:
    model.save_pretrained(folder)
    processor.save_pretrained(folder)
    return str(folder)


def save_sam(folder: Path) -> str:
    """SAM on a 32-pixel ViT of one block."""
    torch.manual_seed(0)
    vision = dict(TINY, hidden_size=16, output_channels=16, image_size=32, patch_size=8, window_size=2, mlp_dim=16)
    config = transformers.SamConfig(
        vision_config=dict(vision, global_attn_indexes=[0], num_pos_feats=8),
        prompt_encoder_config=dict(hidden_size=16, image_size=32, patch_size=8),
        mask_decoder_config=dict(TINY, hidden_size=16, mlp_dim=16, iou_head_hidden_dim=16),
    )
    image_processor = transformers.SamImageProcessor(size={"longest_edge": 32}, pad_size={"height": 32, "width": 32})
    return _save(folder, transformers.SamModel(config), transformers.SamProcessor(image_processor))


def save_grounding_dino(folder: Path) -> str:
    """Grounding DINO with a BERT tokenizer holding bert-base-uncased's special ids."""
    torch.manual_seed(0)
    # out_indices: the three backbone levels Grounding DINO's default Swin gives it
    swin = transformers.SwinConfig(embed_dim=8, depths=[1] * 4, num_heads=[1] * 4, window_size=4, out_indices=[2, 3, 4])
    bert = transformers.BertConfig(vocab_size=1040 + len(WORDS), hidden_size=32, intermediate_size=32, **TINY)
    # two encoder heads: the text-image fusion layers take half as many
    encoder = dict(encoder_layers=1, encoder_ffn_dim=16, encoder_attention_heads=2, encoder_n_points=1)
    decoder = dict(decoder_ffn_dim=16, decoder_attention_heads=1, decoder_n_points=1, num_queries=10)
    # d_model: the smallest the input projections' GroupNorm(32, d_model) allows; two decoder layers, as with
    # one the box heads shared across decoder layers have nothing to tie to
    sizes = dict(d_model=32, decoder_layers=2, max_text_len=32)
    config = transformers.GroundingDinoConfig(backbone_config=swin, text_config=bert, **sizes, **encoder, **decoder)
    processor = transformers.GroundingDinoProcessor(
        transformers.GroundingDinoImageProcessor(size={"shortest_edge": 64, "longest_edge": 96}),
        transformers.BertTokenizer(vocab=_bert_vocab()),
    )
    return _save(folder, transformers.GroundingDinoForObjectDetection(config), processor)


def save_owlv2(folder: Path) -> str:
    """OWLv2 with a CLIP tokenizer."""
    torch.manual_seed(0)
    vocab, merges = _clip_vocab()
    tokens = dict(vocab_size=len(vocab), max_position_embeddings=16, bos_token_id=1, eos_token_id=2, pad_token_id=2)
    config = transformers.Owlv2Config(
        text_config=dict(TINY, hidden_size=16, intermediate_size=16, **tokens),
        vision_config=dict(TINY, hidden_size=16, intermediate_size=16, image_size=32, patch_size=8),
        projection_dim=16,
    )
    processor = transformers.Owlv2Processor(
        transformers.Owlv2ImageProcessor(size={"height": 32, "width": 32}),
        transformers.CLIPTokenizer(vocab=vocab, merges=merges, model_max_length=16),
    )
    return _save(folder, transformers.Owlv2ForObjectDetection(config), processor)


def save_clipseg(folder: Path) -> str:
    """CLIPSeg with a byte-level CLIP tokenizer."""
    # Byte-level BPE with no merges: every byte is a token, so any text tokenizes; files as on the hub.
    alphabet = sorted(ByteLevel.alphabet())
    tokens = alphabet + [c + "</w>" for c in alphabet] + ["<|startoftext|>", "<|endoftext|>"]
    (folder / "vocab.json").write_text(json.dumps({t: i for i, t in enumerate(tokens)}))
    (folder / "merges.txt").write_text("#version: 0.2\n")
    tokenizer = transformers.CLIPTokenizer(
        vocab=str(folder / "vocab.json"), merges=str(folder / "merges.txt"), model_max_length=77
    )
    ids = {"bos_token_id": tokenizer.bos_token_id, "eos_token_id": tokenizer.eos_token_id}
    config = transformers.CLIPSegConfig(
        text_config=dict(
            vocab_size=len(tokenizer),
            hidden_size=32,
            intermediate_size=37,
            num_hidden_layers=2,
            num_attention_heads=4,
            max_position_embeddings=77,
            pad_token_id=tokenizer.pad_token_id,
            **ids,
        ),
        vision_config=dict(
            hidden_size=32,
            intermediate_size=37,
            num_hidden_layers=2,
            num_attention_heads=4,
            image_size=32,
            patch_size=8,
        ),
        projection_dim=32,
        extract_layers=(0, 1),
        reduce_dim=16,
        decoder_num_attention_heads=2,
        decoder_intermediate_size=32,
    )
    torch.manual_seed(0)
    transformers.CLIPSegForImageSegmentation(config).save_pretrained(folder)
    image_processor = transformers.ViTImageProcessor(size={"height": 32, "width": 32})
    transformers.CLIPSegProcessor(image_processor=image_processor, tokenizer=tokenizer).save_pretrained(folder)
    return str(folder)


def save_florence2(folder: Path) -> str:
    """Florence-2 in the format transformers reads natively (not the remote-code one)."""
    specials = ["<poly>", "</poly>", "<sep>"] + [f"<loc_{i}>" for i in range(1000)]
    vocab = {t: i for i, t in enumerate(["<s>", "<pad>", "</s>", "<unk>"] + sorted(ByteLevel.alphabet()))}
    tokenizer = transformers.BartTokenizer(vocab=vocab, merges=[], image_token="<image>", extra_special_tokens=specials)
    text = transformers.BartConfig(
        vocab_size=len(tokenizer),
        d_model=32,
        encoder_layers=1,
        decoder_layers=1,
        encoder_attention_heads=2,
        decoder_attention_heads=2,
        encoder_ffn_dim=32,
        decoder_ffn_dim=32,
        max_position_embeddings=128,
        bos_token_id=tokenizer.bos_token_id,
        eos_token_id=tokenizer.eos_token_id,
        pad_token_id=tokenizer.pad_token_id,
        decoder_start_token_id=tokenizer.eos_token_id,
        forced_bos_token_id=tokenizer.bos_token_id,
    )
    # 64 x 64 input, strides 4 * 2 * 2 * 2: a 2 x 2 map, so 4 spatial tokens + 1 temporal = image_seq_length 5.
    vision = transformers.Florence2VisionConfig(
        depths=(1, 1, 1, 1),
        embed_dim=(8, 16, 16, 32),
        num_heads=(1, 2, 2, 4),
        num_groups=(1, 2, 2, 4),
        window_size=2,
        projection_dim=32,
        max_position_embeddings=8,
        max_temporal_embeddings=4,
        drop_path_rate=0.0,
    )
    config = transformers.Florence2Config(
        text_config=text, vision_config=vision, image_token_id=tokenizer.image_token_id
    )
    torch.manual_seed(0)
    transformers.Florence2ForConditionalGeneration(config).save_pretrained(folder)
    image_processor = transformers.CLIPImageProcessor(
        size={"height": 64, "width": 64}, do_center_crop=False, image_seq_length=5
    )
    transformers.Florence2Processor(
        image_processor=image_processor, tokenizer=tokenizer, post_processor_config={"polygons": {}}
    ).save_pretrained(folder)
    return str(folder)
