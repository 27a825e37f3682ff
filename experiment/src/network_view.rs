//! The network a seed drew, as `network.json` keeps it for the figures and the replay:
//! positions, each agent's neighbours and who was attacked or compromised.

use serde::{Deserialize, Serialize};

/// The network a seed drew, for the figures.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StoredNetworkView")]
pub struct NetworkView {
    pub seed: u64,
    pub positions: Vec<[f64; 3]>,
    /// Each agent's neighbours, ascending. Lists rather than the adjacency matrix: at 10 000
    /// agents the matrix made the file 1.3 GB and its writing half of a short run.
    pub neighbours: Vec<Vec<u32>>,
    pub attacked_agents: Vec<u32>,
    /// Compromised agents (ground truth).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub byzantine_agents: Vec<u32>,
}

impl NetworkView {
    /// Every link once, as `[i, j]` with `i < j`, in order.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        let mut all = Vec::new();
        for (i, list) in self.neighbours.iter().enumerate() {
            all.extend(list.iter().filter(|&&j| j as usize > i).map(|&j| [i as u32, j]));
        }
        all
    }
}

/// `network.json` as read: the neighbour lists, or the adjacency matrix that files written
/// before the lists hold.
#[derive(Deserialize)]
struct StoredNetworkView {
    seed: u64,
    positions: Vec<[f64; 3]>,
    #[serde(default)]
    neighbours: Option<Vec<Vec<u32>>>,
    #[serde(default)]
    adjacency: Option<Vec<Vec<u8>>>,
    attacked_agents: Vec<u32>,
    #[serde(default)]
    byzantine_agents: Vec<u32>,
}

impl TryFrom<StoredNetworkView> for NetworkView {
    type Error = String;

    fn try_from(stored: StoredNetworkView) -> Result<Self, String> {
        let n = stored.positions.len();
        let neighbours = match (stored.neighbours, stored.adjacency) {
            (Some(lists), None) => lists,
            (None, Some(matrix)) => matrix
                .iter()
                .map(|row| row.iter().enumerate().filter(|&(_, &a)| a != 0).map(|(j, _)| j as u32).collect())
                .collect(),
            (Some(_), Some(_)) => return Err("a seed's network has both `neighbours` and `adjacency`".into()),
            (None, None) => return Err("a seed's network has neither `neighbours` nor `adjacency`".into()),
        };
        if neighbours.len() != n {
            return Err(format!("{} agents have positions but {} have neighbours", n, neighbours.len()));
        }
        if let Some((i, j)) =
            neighbours.iter().enumerate().find_map(|(i, list)| list.iter().find(|&&j| j as usize >= n).map(|&j| (i, j)))
        {
            return Err(format!("agent {i} has neighbour {j}, but there are {n} agents"));
        }
        Ok(NetworkView {
            seed: stored.seed,
            positions: stored.positions,
            neighbours,
            attacked_agents: stored.attacked_agents,
            byzantine_agents: stored.byzantine_agents,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn triangle_and_tail() -> NetworkView {
        NetworkView {
            seed: 3,
            positions: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 2.0, 0.0]],
            neighbours: vec![vec![1, 2], vec![0, 2], vec![0, 1, 3], vec![2]],
            attacked_agents: vec![1],
            byzantine_agents: Vec::new(),
        }
    }

    #[test]
    fn lists_round_trip_and_give_each_edge_once() {
        let view = triangle_and_tail();
        let text = serde_json::to_string(&view).expect("serialises");
        assert!(text.contains("\"neighbours\"") && !text.contains("adjacency"), "{text}");
        assert_eq!(serde_json::from_str::<NetworkView>(&text).expect("reads"), view);
        assert_eq!(view.edges(), vec![[0, 1], [0, 2], [1, 2], [2, 3]]);
    }

    #[test]
    fn a_file_with_the_adjacency_matrix_reads_to_the_same_view() {
        let text = r#"{"seed": 3, "positions": [[0,0,0],[1,0,0],[0,1,0],[2,2,0]],
            "adjacency": [[0,1,1,0],[1,0,1,0],[1,1,0,1],[0,0,1,0]], "attacked_agents": [1]}"#;
        assert_eq!(serde_json::from_str::<NetworkView>(text).expect("reads"), triangle_and_tail());
    }

    #[test]
    fn a_broken_network_says_what_is_wrong() {
        let err = |text: &str| serde_json::from_str::<NetworkView>(text).expect_err("refused").to_string();
        let base = r#""seed": 1, "positions": [[0,0,0],[1,0,0]], "attacked_agents": []"#;
        assert!(err(&format!("{{{base}}}")).contains("neither"));
        assert!(err(&format!(r#"{{{base}, "neighbours": [[1]]}}"#)).contains("2 agents have positions but 1"));
        assert!(err(&format!(r#"{{{base}, "neighbours": [[1],[5]]}}"#)).contains("agent 1 has neighbour 5"));
    }
}
