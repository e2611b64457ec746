"""The paper's simulation study (section 5, `gcs-tau bench paper`): scenario -> job -> campaign -> records -> report."""
