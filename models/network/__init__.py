"""YOLOX-Tiny written from scratch: blocks, CSPDarknet backbone, PAFPN neck, decoupled head (+ optional depth head).

Module and parameter names follow the public YOLOX layout so that official COCO weights load by name.
"""
