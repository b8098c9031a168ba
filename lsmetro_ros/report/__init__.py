"""Verification and reproduction reports: markdown, HTML, results.json, figures."""
