"""PAID-ViT: Precision-Aware Illumination-Disentangled Vision Transformer for SPEED+."""

__version__ = "0.1.0"
