//! Materials (reflectivity, glass-like dropouts) and SemanticKITTI class ids.

/// SemanticKITTI class ids used by the simulator (lower 16 bits of a label).
pub mod class {
    /// car (parked / static).
    pub const CAR: u16 = 10;
    /// person standing still.
    pub const PERSON: u16 = 30;
    /// road.
    pub const ROAD: u16 = 40;
    /// parking area.
    pub const PARKING: u16 = 44;
    /// sidewalk (curbs included, as in SemanticKITTI).
    pub const SIDEWALK: u16 = 48;
    /// other-ground (paved yards).
    pub const OTHER_GROUND: u16 = 49;
    /// building.
    pub const BUILDING: u16 = 50;
    /// fence (also guard rails).
    pub const FENCE: u16 = 51;
    /// vegetation (canopies, hedges, bushes).
    pub const VEGETATION: u16 = 70;
    /// trunk.
    pub const TRUNK: u16 = 71;
    /// terrain (grass, soil).
    pub const TERRAIN: u16 = 72;
    /// pole.
    pub const POLE: u16 = 80;
    /// traffic-sign.
    pub const TRAFFIC_SIGN: u16 = 81;
    /// other-object (bins, bollards).
    pub const OTHER_OBJECT: u16 = 99;
    /// moving-car.
    pub const MOVING_CAR: u16 = 252;
    /// moving-bicyclist.
    pub const MOVING_BICYCLIST: u16 = 253;
    /// moving-person.
    pub const MOVING_PERSON: u16 = 254;

    /// The ground classes (for ground-share figures).
    pub const GROUND: [u16; 5] = [ROAD, PARKING, SIDEWALK, OTHER_GROUND, TERRAIN];
    /// The dynamic classes.
    pub const MOVING: [u16; 3] = [MOVING_CAR, MOVING_BICYCLIST, MOVING_PERSON];
}

/// Compose a SemanticKITTI label.
pub fn label(class: u16, instance: u16) -> u32 {
    u32::from(class) | (u32::from(instance) << 16)
}

/// A surface material.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Name (for docs and debugging).
    pub name: &'static str,
    /// Mean reflectivity in [0, 1].
    pub reflectivity: f64,
    /// Relative spread of the reflectivity between objects and patches.
    pub spread: f64,
    /// Probability that a ray hitting it returns nothing (glass, specular paint).
    pub dropout: f64,
}

/// Material indices (into [`MATERIALS`]).
pub mod mat {
    /// Asphalt.
    pub const ASPHALT: u16 = 0;
    /// Painted lane marking.
    pub const MARKING: u16 = 1;
    /// Concrete / paving stones.
    pub const CONCRETE: u16 = 2;
    /// Grass and soil.
    pub const GRASS: u16 = 3;
    /// Facade (plaster, brick).
    pub const FACADE: u16 = 4;
    /// Window glass.
    pub const GLASS: u16 = 5;
    /// Car paint.
    pub const PAINT: u16 = 6;
    /// Car windows.
    pub const CAR_GLASS: u16 = 7;
    /// Tyres.
    pub const RUBBER: u16 = 8;
    /// Metal (poles, rails).
    pub const METAL: u16 = 9;
    /// Retro-reflective sign face.
    pub const SIGN: u16 = 10;
    /// Bark.
    pub const BARK: u16 = 11;
    /// Leaves.
    pub const LEAVES: u16 = 12;
    /// Clothing.
    pub const CLOTH: u16 = 13;
    /// Roof tiles.
    pub const ROOF: u16 = 14;
    /// Wood (fences).
    pub const WOOD: u16 = 15;
}

/// The material table.
pub const MATERIALS: [Material; 16] = [
    Material { name: "asphalt", reflectivity: 0.24, spread: 0.25, dropout: 0.0 },
    Material { name: "marking", reflectivity: 0.62, spread: 0.15, dropout: 0.0 },
    Material { name: "concrete", reflectivity: 0.30, spread: 0.25, dropout: 0.0 },
    Material { name: "grass", reflectivity: 0.36, spread: 0.30, dropout: 0.0 },
    Material { name: "facade", reflectivity: 0.30, spread: 0.45, dropout: 0.0 },
    Material { name: "glass", reflectivity: 0.06, spread: 0.5, dropout: 0.5 },
    Material { name: "paint", reflectivity: 0.28, spread: 0.6, dropout: 0.05 },
    Material { name: "car-glass", reflectivity: 0.04, spread: 0.5, dropout: 0.7 },
    Material { name: "rubber", reflectivity: 0.05, spread: 0.3, dropout: 0.1 },
    Material { name: "metal", reflectivity: 0.35, spread: 0.35, dropout: 0.05 },
    Material { name: "sign", reflectivity: 0.95, spread: 0.05, dropout: 0.0 },
    Material { name: "bark", reflectivity: 0.22, spread: 0.3, dropout: 0.0 },
    Material { name: "leaves", reflectivity: 0.34, spread: 0.35, dropout: 0.0 },
    Material { name: "cloth", reflectivity: 0.22, spread: 0.6, dropout: 0.0 },
    Material { name: "roof", reflectivity: 0.18, spread: 0.4, dropout: 0.0 },
    Material { name: "wood", reflectivity: 0.30, spread: 0.3, dropout: 0.0 },
];
