"""What a lift run reports: report.json's schema, report.md, and the figures."""
