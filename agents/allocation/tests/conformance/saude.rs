//! SAUDE conformance (paper Sect. 4, Fig. 5 and 6).
