"""The field's pretrained grounders on Hugging Face ``transformers`` (the ``zoo`` extra).

Each is registered by name in ``grounding.base`` and imported only when loaded, so ``import grounding``
never needs transformers. Weights come from the Hugging Face cache (``HF_HOME``; ``HF_HUB_OFFLINE=1`` for
no network) or from a local folder written by ``save_pretrained``.
"""
