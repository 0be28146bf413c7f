"""Stages of the paper pipeline: each computes one section once and returns its outputs."""
