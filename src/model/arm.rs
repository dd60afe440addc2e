//! The arm's parameters: n rigid links in a chain, each carrying a flexible
//! joint at its proximal end (joint 1 joins link 1 to the ground).

use serde::Serialize;

/// One rigid link and the flexible joint at its proximal end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Link {
    /// a_i: joint to joint.
    pub length_m: f64,
    /// l_i: centroid distance from the proximal joint, along the link.
    pub centroid_m: f64,
    /// m_i.
    pub mass_kg: f64,
    /// I_i: central moment of inertia about the centroid.
    pub inertia_kg_m2: f64,
    /// k_i of the joint at the proximal end.
    pub stiffness_nm_per_rad: f64,
    /// xi_i of the joint at the proximal end (an input, never a constant).
    pub damping_ratio: f64,
}

/// A planar chain of links with flexible joints and an optional payload.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Arm {
    /// Base first.
    pub links: Vec<Link>,
    /// Lump mass at the tip of the last link (thesis 6.3).
    pub payload_mass_kg: f64,
    /// Central inertia of the payload (rotates with the last link).
    pub payload_inertia_kg_m2: f64,
}

impl Arm {
    /// Number of links (= joints = degrees of freedom).
    pub fn dof(&self) -> usize {
        self.links.len()
    }

    /// An arm of `n` identical links without payload.
    pub fn uniform(n: usize, link: Link) -> Arm {
        Arm {
            links: vec![link; n],
            payload_mass_kg: 0.0,
            payload_inertia_kg_m2: 0.0,
        }
    }

    /// The thesis link (Table AI) with the measured damping ratio 0.00175.
    pub fn thesis_link() -> Link {
        Link {
            length_m: 0.277,
            centroid_m: 0.1385,
            mass_kg: 0.129399,
            inertia_kg_m2: 0.000799776,
            stiffness_nm_per_rad: 0.326,
            damping_ratio: 0.00175,
        }
    }
}
