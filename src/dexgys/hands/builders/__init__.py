"""Builders that turn upstream hand descriptions into one MuJoCo spec per hand."""
